"""`srcp` subcommands end to end on tiny sizes."""

import json

import numpy as np
import pytest
import torch

from srcp_sb3.cli import main
from srcp_sb3.runs import RunConfig, checkpoints, load_run_model

TINY = {"repr_dim": 16, "encoder_hidden_dim": 16, "icm_hidden_dim": 16, "sf_hidden_dim": 16,
        "sf_embed_dim": 16, "phi_hidden_dim": 16, "backward_hidden_dim": 16,
        "actor_hidden_dim": 16, "actor_embed_dim": 16, "t_dim": 8}


@pytest.fixture(scope="module")
def maze_data(tmp_path_factory):
    out = tmp_path_factory.mktemp("data") / "maze"
    assert main(["collect", "--domain", "point_mass_maze", "--agent", "random_skill",
                 "--episodes", "3", "--max-episode-steps", "40", "--out", str(out),
                 "--workers", "0", "--no-progress"]) == 0
    return out


def pretrain_args(data, out, steps, *extra):
    return ["pretrain", "--domain", "point_mass_maze", "--dataset", str(data),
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


def test_pretrain_resume_equals_uninterrupted(maze_data, tmp_path):
    full, part = tmp_path / "full", tmp_path / "part"
    assert main(pretrain_args(maze_data, full, 6)) == 0
    assert main(pretrain_args(maze_data, part, 3)) == 0
    assert [s for s, _ in checkpoints(part)] == [3]
    # Continue the interrupted run to 6 steps from its checkpoint.
    assert main(pretrain_args(maze_data, part, 6, "--resume")) == 0
    a, b = params(full), params(part)
    assert a.keys() == b.keys()
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0, msg=k)
    assert [s for s, _ in checkpoints(full)] == [3, 6]


def test_pretrain_refuses_to_overwrite_and_checks_resume_settings(maze_data, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(pretrain_args(maze_data, run, 3)) == 0
    assert main(pretrain_args(maze_data, run, 3)) == 1
    assert "--resume" in capsys.readouterr().err
    bad = pretrain_args(maze_data, run, 6, "--resume", "--seed", "5")
    assert main(bad) == 1
    assert "different settings" in capsys.readouterr().err


def test_eval_report_and_errors(maze_data, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(pretrain_args(maze_data, run, 3)) == 0
    assert main(["eval", "--run", str(run), "--episodes", "2", "--inference-transitions", "50",
                 "--max-episode-steps", "10", "--no-progress"]) == 0
    result = json.loads(next((run / "eval").glob("*.json")).read_text())
    assert set(result["returns"]) == {"reach_top_left", "reach_top_right", "reach_bottom_left",
                                      "reach_bottom_right"}
    assert all(len(v) == 2 for v in result["returns"].values())
    assert result["n_inference"] == 50
    assert main(["report", str(run), "--out", str(tmp_path / "rep")]) == 0
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "| point_mass_maze | reach_top_left |" in text
    assert (tmp_path / "rep" / "returns.png").exists()

    assert main(["eval", "--run", str(tmp_path / "nope")]) == 1
    assert "not a run folder" in capsys.readouterr().err
    # A checkpoint of another domain: the run says cheetah, the model is a maze model.
    cfg = RunConfig.load(run)
    cfg.domain = "cheetah"
    cfg.save(run)
    with pytest.raises(ValueError, match="another domain"):
        load_run_model(run)


def test_config_file_sets_flags(maze_data, tmp_path):
    conf = tmp_path / "sweep.json"
    args = pretrain_args(maze_data, tmp_path / "run", 2)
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
    for png in ("returns.png", "saliency_srcp_walker.png"):
        assert (report.parent / png).read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "walk.gif").exists()
    np.testing.assert_equal(len(json.loads(next(
        (tmp_path / "runs" / "srcp_walker" / "eval").glob("*.json")).read_text())["returns"]), 4)
