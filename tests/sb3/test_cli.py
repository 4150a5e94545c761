"""`srcp` subcommands end to end on tiny sizes."""

import json

import numpy as np
import pytest
import torch

from srcp_sb3.cli import main
from srcp_sb3.evaluation import EVALUATION_VERSION
from srcp_sb3.runs import RunConfig, checkpoints, load_run_model

TINY = {"repr_dim": 16, "encoder_hidden_dim": 16, "icm_hidden_dim": 16, "sf_hidden_dim": 16,
        "sf_embed_dim": 16, "phi_hidden_dim": 16, "backward_hidden_dim": 16,
        "actor_hidden_dim": 16, "actor_embed_dim": 16, "t_dim": 8}


def collect_args(domain, out, episodes=3, steps=40, agent="random_skill"):
    return ["collect", "--domain", domain, "--agent", agent, "--episodes", str(episodes),
            "--max-episode-steps", str(steps), "--out", str(out), "--workers", "0",
            "--no-progress"]


@pytest.fixture(scope="module")
def walker_data(tmp_path_factory):
    """Walker states: every task's reward varies, so skills can be inferred from it."""
    out = tmp_path_factory.mktemp("data") / "walker"
    assert main(collect_args("walker", out)) == 0
    return out


@pytest.fixture(scope="module")
def maze_data(tmp_path_factory):
    out = tmp_path_factory.mktemp("data") / "maze"
    assert main(collect_args("point_mass_maze", out)) == 0
    return out


def pretrain_args(data, out, steps, *extra, domain="walker"):
    return ["pretrain", "--domain", domain, "--dataset", str(data),
            "--obs-type", "states", "--steps", str(steps), "--batch-size", "16",
            "--checkpoint-every", "3", "--policy-kwargs", json.dumps(TINY),
            "--hyperparameters", json.dumps({"z_dim": 4}), "--out", str(out),
            "--verbose", "0", "--no-progress", *extra]


def params(run):
    _, model = load_run_model(run)
    return {k: v.clone() for k, v in model.policy.state_dict().items() if torch.is_tensor(v)}


def test_help_lists_every_subcommand(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    text = capsys.readouterr().out
    for cmd in ("collect", "render", "pretrain", "eval", "report", "saliency", "video", "demo"):
        assert cmd in text


def test_pretrain_resume_equals_uninterrupted(walker_data, tmp_path):
    full, part = tmp_path / "full", tmp_path / "part"
    assert main(pretrain_args(walker_data, full, 6)) == 0
    assert main(pretrain_args(walker_data, part, 3)) == 0
    assert [s for s, _ in checkpoints(part)] == [3]
    # Continue the interrupted run to 6 steps from its checkpoint.
    assert main(pretrain_args(walker_data, part, 6, "--resume")) == 0
    a, b = params(full), params(part)
    assert a.keys() == b.keys()
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0, msg=k)
    assert [s for s, _ in checkpoints(full)] == [3, 6]


def test_pretrain_refuses_to_overwrite_and_checks_resume_settings(walker_data, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(pretrain_args(walker_data, run, 3)) == 0
    assert main(pretrain_args(walker_data, run, 3)) == 1
    assert "--resume" in capsys.readouterr().err
    bad = pretrain_args(walker_data, run, 6, "--resume", "--seed", "5")
    assert main(bad) == 1
    assert "different settings" in capsys.readouterr().err


def test_eval_report_and_errors(walker_data, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(pretrain_args(walker_data, run, 3)) == 0
    assert main(["eval", "--run", str(run), "--episodes", "2", "--inference-transitions", "50",
                 "--max-episode-steps", "10", "--no-progress"]) == 0
    result = json.loads(next((run / "eval").glob("*.json")).read_text())
    assert set(result["returns"]) == {"stand", "walk", "run", "flip"}
    assert all(len(v) == 2 for v in result["returns"].values())
    assert result["n_inference"] == 50
    assert main(["report", str(run), "--out", str(tmp_path / "rep")]) == 0
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "| walker | walk |" in text
    assert (tmp_path / "rep" / "returns.png").exists()

    assert main(["eval", "--run", str(tmp_path / "nope")]) == 1
    assert "not a run folder" in capsys.readouterr().err
    # A checkpoint of another domain: the run says cheetah, the model is a walker model.
    cfg = RunConfig.load(run)
    cfg.domain = "cheetah"
    cfg.save(run)
    with pytest.raises(ValueError, match="another domain"):
        load_run_model(run)


def test_config_file_sets_flags(walker_data, tmp_path):
    conf = tmp_path / "sweep.json"
    args = pretrain_args(walker_data, tmp_path / "run", 2)
    conf.write_text(json.dumps({"steps": 3, "seed": 7}))
    drop = args.index("--steps")
    args = args[:drop] + args[drop + 2:] + ["--config", str(conf)]
    assert main(args) == 0
    cfg = RunConfig.load(tmp_path / "run")
    assert (cfg.steps, cfg.seed) == (3, 7)
    conf.write_text(json.dumps({"no_such_flag": 1}))
    with pytest.raises(SystemExit):
        main(args)


@pytest.mark.slow
def test_demo_quick(tmp_path):
    from srcp_sb3.demo import run_demo

    report = run_demo(tmp_path, quick=True)
    text = report.read_text()
    assert "| walker | walk |" in text and "saliency" in text
    assert "## Linear probe of the encoder" in text
    assert "## Returns under distraction color_hard" in text
    for png in ("returns.png", "saliency_srcp_walker.png", "probe.png"):
        assert (report.parent / png).read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "walk.gif").exists()
    assert text.startswith("# SRCP zero-shot report\n\n**A smoke run, not a result:**")
    assert "](walk.gif)" in text and "](domains.png)" in text and "](color_hard.png)" in text
    assert "task 'walk', skill inferred from 40 reward-labelled" in text and "return " in text
    from srcp_sb3.runs import checkpoints

    run = tmp_path / "runs" / "srcp_walker"
    assert (run / "model.zip").exists() and not checkpoints(run)  # only the final model
    np.testing.assert_equal(len(json.loads(next(
        (tmp_path / "runs" / "srcp_walker" / "eval").glob("*.json")).read_text())["returns"]), 4)


def test_goal_protocol_eval_and_report(maze_data, walker_data, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(pretrain_args(maze_data, run, 2, domain="point_mass_maze")) == 0
    assert main(["eval", "--run", str(run), "--protocol", "goal", "--tasks", "reach_top_left",
                 "--episodes", "2", "--max-episode-steps", "10", "--no-progress",
                 "--goal-source", "target", "--skill-update", "per_episode"]) == 0
    assert "reached the goal in" in capsys.readouterr().out
    result = json.loads(next((run / "eval").glob("*_goal_*.json")).read_text())
    assert result["settings"] == {"goal": "target", "skill": "per_episode", "len": 10}
    assert result["protocol"] == "goal" and len(result["success"]["reach_top_left"]) == 2
    assert main(["report", str(run), "--out", str(tmp_path / "rep")]) == 0
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "## Goal reaching" in text and "reach_top_left (goal)" in text
    walker_run = tmp_path / "walker"
    assert main(pretrain_args(walker_data, walker_run, 1)) == 0
    assert main(["eval", "--run", str(walker_run), "--protocol", "goal"]) == 1
    assert "point_mass_maze" in capsys.readouterr().err


def test_pretrain_with_eval_every_logs_eval_returns(walker_data, tmp_path):
    from srcp_sb3.report import read_progress

    run = tmp_path / "run"
    assert main(pretrain_args(walker_data, run, 4, "--eval-every", "2", "--eval-inference", "30",
                              "--hyperparameters", json.dumps({"z_dim": 4}))) == 0
    log = read_progress(run)
    assert np.isfinite(log["eval/walk"]).sum() == 2
    saved = np.load(run / "evaluations.npz")
    assert saved["results"].shape == (2, 4, 1)
    # Evaluating while training changes nothing about the trained parameters.
    plain = tmp_path / "plain"
    assert main(pretrain_args(walker_data, plain, 4)) == 0
    a, b = params(run), params(plain)
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0, msg=k)


@pytest.fixture(scope="module")
def pixel_run(tmp_path_factory):
    """A 2-step pixel run on a tiny rendered walker dataset."""
    base = tmp_path_factory.mktemp("pix")
    data = base / "walker"
    assert main(collect_args("walker", data, episodes=2, steps=12)) == 0
    run = base / "run"
    assert main(["pretrain", "--domain", "walker", "--dataset", str(data),
                 "--render-quality", "fast", "--steps", "2", "--batch-size", "4",
                 "--checkpoint-every", "2", "--policy-kwargs", json.dumps(TINY),
                 "--hyperparameters", json.dumps({"z_dim": 4}), "--out", str(run),
                 "--verbose", "0", "--no-progress"]) == 0
    return run


def test_saliency_command_writes_a_png_grid(pixel_run, tmp_path, capsys):
    out = tmp_path / "pics"
    assert main(["saliency", "--run", str(pixel_run), "--out", str(out), "--frames", "2",
                 "--task", "walk"]) == 0
    png = out / "saliency_walker.png"
    assert str(png) in capsys.readouterr().out
    assert png.read_bytes()[:4] == b"\x89PNG"
    import matplotlib.image as mpimg

    h, w = mpimg.imread(png).shape[:2]
    assert w > h  # frames in rows, observation | mask | heatmap in columns


def test_saliency_of_several_runs_compares_them_on_the_same_frames(pixel_run, tmp_path,
                                                                   capsys):
    import matplotlib.image as mpimg

    from srcp_sb3.runs import RunConfig

    cfg = RunConfig.load(pixel_run)
    runs = {}
    for method in ("hilp", "fb"):
        runs[method] = tmp_path / method
        assert main(["pretrain", "--domain", "walker", "--dataset", cfg.dataset, "--method",
                     method, "--render-quality", "fast", "--steps", "1", "--batch-size", "4",
                     "--policy-kwargs", json.dumps(TINY), "--hyperparameters",
                     json.dumps({"z_dim": 4}), "--out", str(runs[method]), "--verbose", "0",
                     "--no-progress"]) == 0
    out = tmp_path / "pics"
    assert main(["saliency", "--run", str(pixel_run), str(runs["hilp"]), str(runs["fb"]),
                 "--out", str(out), "--frames", "3"]) == 0
    png = out / "attention_walker_srcp_hilp_fb.png"
    assert str(png) in capsys.readouterr().out
    h, w = mpimg.imread(png).shape[:2]
    assert w > h  # 3 frames in rows; observation + 3 methods in columns
    # Runs that see other frames cannot share a figure.
    other = tmp_path / "default_look"
    assert main(["pretrain", "--domain", "walker", "--dataset", cfg.dataset, "--steps", "1",
                 "--batch-size", "4", "--policy-kwargs", json.dumps(TINY), "--hyperparameters",
                 json.dumps({"z_dim": 4}), "--out", str(other), "--verbose", "0",
                 "--no-progress"]) == 0
    assert main(["saliency", "--run", str(pixel_run), str(other), "--out", str(out)]) == 1
    assert "different frames" in capsys.readouterr().err


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_video_command_writes_an_episode(pixel_run, tmp_path, capsys, suffix):
    import imageio.v3 as iio

    out = tmp_path / f"ep{suffix}"
    assert main(["video", "--run", str(pixel_run), "--task", "walk",
                 "--out", str(out), "--max-steps", "6"]) == 0
    assert "Episode return" in capsys.readouterr().out
    frames = iio.imread(out, index=None)
    assert frames.shape[0] == 6 and frames.shape[-1] == 3
    assert not list(tmp_path.glob(".*tmp*"))  # written atomically, no leftovers


def test_video_and_saliency_errors(pixel_run, walker_data, tmp_path, capsys):
    assert main(["video", "--run", str(pixel_run), "--task", "walk",
                 "--out", str(tmp_path / "ep.avi")]) == 1
    assert ".gif" in capsys.readouterr().err
    run = tmp_path / "states"
    assert main(pretrain_args(walker_data, run, 1)) == 0
    assert main(["saliency", "--run", str(run)]) == 1
    assert "pixel run" in capsys.readouterr().err


def test_killed_pretraining_resumes_to_the_uninterrupted_result(walker_data, tmp_path):
    """SIGKILL mid-run (no chance to clean up), then --resume: same parameters as no kill."""
    import os
    import signal
    import subprocess
    import sys
    import time

    steps, every = 60, 10
    run = tmp_path / "killed"
    cmd = [sys.executable, "-m", "srcp_sb3", *pretrain_args(walker_data, run, steps)]
    cmd[cmd.index("--checkpoint-every") + 1] = str(every)
    # Same thread count as this process: float sums depend on it.
    env = {**os.environ, "OMP_NUM_THREADS": str(torch.get_num_threads())}
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    deadline = time.monotonic() + 300
    while not checkpoints(run) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    saved = [s for s, _ in checkpoints(run)]
    assert saved and saved[-1] < steps, "the run finished before it could be killed"
    assert not (run / "model.zip").exists()

    resume = pretrain_args(walker_data, run, steps, "--resume")
    resume[resume.index("--checkpoint-every") + 1] = str(every)
    assert main(resume) == 0
    full = pretrain_args(walker_data, tmp_path / "full", steps)
    full[full.index("--checkpoint-every") + 1] = str(every)
    assert main(full) == 0
    a, b = params(run), params(tmp_path / "full")
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0, msg=k)


def test_domain_preset_reaches_the_model(tmp_path):
    from srcp_sb3.methods import domain_preset

    assert domain_preset("hilp_authors", "quadruped") == {"hilp_discount": 0.98,
                                                          "sf_q_loss_only": True}
    assert domain_preset("hilp_authors", "walker") == {} and domain_preset(None, "jaco") == {}
    with pytest.raises(ValueError, match="hilp_authors"):
        domain_preset("hilp_paper", "walker")
    data = tmp_path / "cheetah"
    assert main(collect_args("cheetah", data, episodes=2, steps=20)) == 0
    for preset, discount in ((None, 0.96), ("hilp_authors", 0.98)):
        run = tmp_path / f"run_{preset}"
        extra = ["--method", "hilp"] + (["--domain-preset", preset] if preset else [])
        assert main(pretrain_args(data, run, 1, *extra, domain="cheetah")) == 0
        _, model = load_run_model(run)
        assert model.hilp_discount == discount and RunConfig.load(run).domain_preset == preset


def test_evaluations_with_other_settings_or_tasks_keep_earlier_results(walker_data, tmp_path,
                                                                       capsys):
    run = tmp_path / "run"
    assert main(pretrain_args(walker_data, run, 1, "--method", "hilp")) == 0
    base = ["eval", "--run", str(run), "--inference-transitions", "40",
            "--max-episode-steps", "5", "--no-progress"]
    assert main([*base, "--tasks", "walk", "--episodes", "1"]) == 0
    assert "Actions: deterministic" in capsys.readouterr().out  # HILP's DDPG mean
    assert main([*base, "--tasks", "stand", "--episodes", "1"]) == 0
    files = sorted((run / "eval").glob("*.json"))
    assert len(files) == 1  # same settings: the second task joined the first
    assert set(json.loads(files[0].read_text())["returns"]) == {"walk", "stand"}
    assert main([*base, "--tasks", "walk", "--episodes", "2", "--stochastic"]) == 0
    assert main([*base, "--tasks", "walk", "--episodes", "1", "--rounds", "2"]) == 0
    files = sorted((run / "eval").glob("*.json"))
    assert len(files) == 3
    assert json.loads(files[0].read_text())["returns"].keys() == {"walk", "stand"}
    modes = {json.loads(f.read_text())["deterministic"] for f in files}
    assert modes == {True, False}
    # Another episode length gives other returns: its own file, the 5-step stand kept.
    first = files[0]
    stand = json.loads(first.read_text())["returns"]["stand"]
    shorter = [a if a != "5" else "3" for a in base]
    assert main([*shorter, "--tasks", "stand", "--episodes", "1"]) == 0
    files = sorted((run / "eval").glob("*.json"))
    assert len(files) == 4
    assert json.loads(first.read_text())["returns"]["stand"] == stand
    short = [json.loads(f.read_text()) for f in files if "len-3" in f.name]
    assert len(short) == 1 and short[0]["meta"]["episode_steps"] == 3
    assert "len-5" in first.name and short[0]["returns"].keys() == {"stand"}
    # Two lengths in one row are not pooled (issue 37): the report names them.
    assert main(["report", str(run), "--out", str(tmp_path / "rep")]) == 1
    assert "walker stand pools episodes of 3 and 5 steps" in capsys.readouterr().err
    same = [str(f) for f in files if "len-3" not in f.name]
    assert main(["report", *same, "--out", str(tmp_path / "rep")]) == 0
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "## Evaluation settings" in text and "| hilp | 1 | reward | stochastic | 1 × 2 |" in text
    assert "hilp [inf40_len-5_deterministic]" in text  # settings are not averaged together

    bad = tmp_path / "corrupt.json"
    bad.write_text("{not json")
    assert main(["report", str(files[0]), str(bad), "--out", str(tmp_path / "rep2")]) == 1
    assert "corrupt.json" in capsys.readouterr().err


def _evaluated_run(walker_data, tmp_path):
    """A 1-step HILP run evaluated on walk and stand: (run, the eval command, its file)."""
    run = tmp_path / "run"
    assert main(pretrain_args(walker_data, run, 1, "--method", "hilp")) == 0
    base = ["eval", "--run", str(run), "--inference-transitions", "40",
            "--max-episode-steps", "5", "--episodes", "1", "--no-progress"]
    assert main([*base, "--tasks", "walk", "stand"]) == 0
    (first,) = (run / "eval").glob("*.json")
    return run, base, first


def test_a_run_trained_on_keeps_its_earlier_evaluation_apart(walker_data, tmp_path):
    """Trained on past an evaluation, then evaluated on one task: the new file merged the
    earlier model's other tasks in and labelled them all with the new step count."""
    run, base, first = _evaluated_run(walker_data, tmp_path)
    earlier = json.loads(first.read_text())
    assert main(pretrain_args(walker_data, run, 2, "--method", "hilp", "--resume")) == 0
    assert main([*base, "--tasks", "walk"]) == 0
    now = json.loads(first.read_text())
    assert now["meta"]["steps"] == 2 and set(now["returns"]) == {"walk"}
    (kept,) = [f for f in (run / "eval").glob("*.json") if f != first]
    assert "step-1" in kept.name
    kept = json.loads(kept.read_text())
    assert kept["meta"]["steps"] == 1 and kept["returns"] == earlier["returns"]
    assert main([*base, "--tasks", "stand"]) == 0  # the same model: joins its file
    assert set(json.loads(first.read_text())["returns"]) == {"walk", "stand"}
    assert len(list((run / "eval").glob("*.json"))) == 2


def test_an_older_evaluation_codes_file_is_kept_apart(walker_data, tmp_path):
    """The same model, seed and settings evaluated by older code (before the actor's samples
    followed the episode seed) gave other returns: its file is kept under its own name, and
    not merged into, or reused as, the new evaluation."""
    run, base, first = _evaluated_run(walker_data, tmp_path)
    older = json.loads(first.read_text())
    assert older.pop("evaluation_version") == EVALUATION_VERSION
    older["returns"] = {"walk": [-7.0], "stand": [-8.0]}
    first.write_text(json.dumps(older))  # as a file of the earlier code (no version key)
    assert main([*base, "--tasks", "walk"]) == 0
    now = json.loads(first.read_text())
    assert now["evaluation_version"] == EVALUATION_VERSION and set(now["returns"]) == {"walk"}
    (kept,) = [f for f in (run / "eval").glob("*.json") if f != first]
    assert "evaluation-1" in kept.name
    assert json.loads(kept.read_text())["returns"] == older["returns"]


def test_a_report_does_not_pool_two_budgets_as_seeds(walker_data, tmp_path):
    """Runs of one method trained for other numbers of steps were averaged as its seeds."""
    runs = [tmp_path / "short", tmp_path / "long"]
    for run, steps in zip(runs, (1, 2), strict=True):
        assert main(pretrain_args(walker_data, run, steps, "--method", "hilp")) == 0
        assert main(["eval", "--run", str(run), "--tasks", "stand", "--episodes", "1",
                     "--inference-transitions", "40", "--max-episode-steps", "5",
                     "--no-progress"]) == 0
    assert main(["report", *map(str, runs), "--out", str(tmp_path / "rep")]) == 0
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "hilp [1 steps]" in text and "hilp [2 steps]" in text
    assert "| hilp | 1 | reward |" in text and "| hilp | 2 | reward |" in text  # settings
    assert main(["report", str(runs[1]), "--out", str(tmp_path / "one")]) == 0
    assert "hilp [" not in (tmp_path / "one" / "report.md").read_text()  # one budget: plain
    from srcp_sb3.report import write_report  # a sweep names each cell's column

    text = write_report(runs, tmp_path / "rep3", labels={
        runs[0]: "hilp (a)", str(runs[1]): "hilp (b)"}).read_text()
    assert "| hilp (a) | hilp (b) |" in text and "steps]" not in text


def test_an_evaluation_seed_is_a_setting_not_another_run(walker_data, tmp_path, capsys):
    """`eval --seed 7` of a seed-0 run: the result keeps training seed 0 and records the
    evaluation seed among its settings, so the report neither lists a run "seed7" nor pools
    it with the run's own evaluation."""
    run = tmp_path / "run"
    assert main(pretrain_args(walker_data, run, 1, "--method", "hilp")) == 0
    base = ["eval", "--run", str(run), "--tasks", "stand", "--episodes", "1",
            "--inference-transitions", "40", "--max-episode-steps", "5", "--no-progress"]
    assert main(base) == 0 and main([*base, "--seed", "7"]) == 0
    results = [json.loads(f.read_text()) for f in sorted((run / "eval").glob("*.json"))]
    assert len(results) == 2 and {r["seed"] for r in results} == {0}
    assert [r["settings"].get("eval_seed") for r in results].count(7) == 1
    assert main(["report", str(run), "--out", str(tmp_path / "rep")]) == 0
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "seed7" not in text and "eval_seed-7" in text
