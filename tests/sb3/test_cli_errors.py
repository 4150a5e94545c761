"""The command line on bad input and misuse: one clear line, exit 1, nothing left behind that
blocks the corrected command, and nothing the user had is lost."""

import json
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from test_cli import collect_args, pretrain_args

from srcp_sb3.cli import main
from srcp_sb3.runs import RunConfig, model_steps


@pytest.fixture(scope="module")
def walker_data(tmp_path_factory):
    out = tmp_path_factory.mktemp("data") / "walker"
    assert main(collect_args("walker", out, episodes=2, steps=30)) == 0
    return out


def err(capsys) -> str:
    text = capsys.readouterr().err
    assert "Traceback" not in text
    return text


@pytest.mark.parametrize("content, suffix, match", [
    (None, ".json", "does not exist"), ("{bad", ".json", "not valid JSON"),
    ("steps = [", ".toml", "not valid TOML"), ("steps: 3", ".yaml", "use a .json or .toml"),
    ("[1, 2]", ".json", "table of flag values")])
def test_config_file_errors_are_one_line(walker_data, tmp_path, capsys, content, suffix, match):
    conf = tmp_path / f"c{suffix}"
    if content is not None:
        conf.write_text(content)
    args = pretrain_args(walker_data, tmp_path / "run", 1) + ["--config", str(conf)]
    assert main(args) == 1
    assert match in err(capsys)


def test_a_failed_start_leaves_nothing_that_blocks_the_fix(walker_data, tmp_path, capsys):
    run = tmp_path / "run"
    bad = pretrain_args(walker_data, run, 2)
    bad[bad.index("--hyperparameters") + 1] = json.dumps({"z_dim": 4, "no_such_option": 1})
    assert main(bad) == 1
    assert "no_such_option" in err(capsys)
    missing = pretrain_args(tmp_path / "nowhere", run, 2)
    assert main(missing) == 1
    assert "No dataset" in err(capsys)
    assert not (run / "config.json").exists()
    assert main(pretrain_args(walker_data, run, 2)) == 0  # the corrected command just works
    listy = pretrain_args(walker_data, tmp_path / "other", 2)
    listy[listy.index("--policy-kwargs") + 1] = "[1]"
    with pytest.raises(SystemExit):
        main(listy)
    assert "JSON object" in err(capsys)


@pytest.mark.parametrize("flags, match", [(["--steps", "-5"], "steps must be a positive"),
                                          (["--batch-size", "1"], "at least 2")])
def test_nonsense_sizes_are_refused(walker_data, tmp_path, capsys, flags, match):
    args = pretrain_args(walker_data, tmp_path / "run", 2)
    i = args.index(flags[0])
    args[i + 1] = flags[1]
    assert main(args) == 1
    assert match in err(capsys)
    assert not (tmp_path / "run" / "model.zip").exists()


def test_resume_never_replaces_a_newer_model(walker_data, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(pretrain_args(walker_data, run, 4)) == 0  # checkpoints every 3: step 3
    before = (run / "model.zip").read_bytes()
    assert model_steps(run / "model.zip") == 4
    assert main(pretrain_args(walker_data, run, 3, "--resume")) == 1
    assert "already trained for 4 steps" in err(capsys)
    assert (run / "model.zip").read_bytes() == before
    assert main(pretrain_args(walker_data, run, 4, "--resume")) == 0  # nothing to do, kept
    assert model_steps(run / "model.zip") == 4


def test_resume_after_the_dataset_changed_is_refused(tmp_path, capsys):
    data = tmp_path / "walker"
    assert main(collect_args("walker", data, episodes=2, steps=20)) == 0
    run = tmp_path / "run"
    assert main(pretrain_args(data, run, 3)) == 0
    assert RunConfig.load(run).dataset_fingerprint
    assert main(collect_args("walker", data, episodes=3, steps=20)) == 0  # one more episode
    assert main(pretrain_args(data, run, 6, "--resume")) == 1
    assert "episode files" in err(capsys)


def test_eval_errors(walker_data, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(pretrain_args(walker_data, run, 1)) == 0
    assert main(["eval", "--run", str(run), "--episodes", "0"]) == 1
    assert "n_episodes must be a positive" in err(capsys)
    assert main(["eval", "--run", str(run), "--checkpoint", str(tmp_path / "nope.zip")]) == 1
    assert "No checkpoint file" in err(capsys) and not (run / "eval").exists()


def test_a_warning_is_one_line_naming_the_command(walker_data, tmp_path, capsys):
    """As a user runs it (pytest records warnings instead of printing them): the warning is
    one line that names the command, without the library's file and source line."""
    run = tmp_path / "run"
    assert main(pretrain_args(walker_data, run, 1)) == 0
    shown = warnings.formatwarning
    done = subprocess.run(
        [sys.executable, "-m", "srcp_sb3", "eval", "--run", str(run), "--tasks", "stand",
         "--episodes", "1", "--max-episode-steps", "3", "--inference-transitions", "100000",
         "--no-progress"], capture_output=True, text=True, env={**os.environ,
                                                                  "OMP_NUM_THREADS": "1"})
    assert done.returncode == 0, done.stderr
    lines = [x for x in done.stderr.splitlines() if "warning" in x.lower()]
    assert lines and lines[0].startswith("srcp eval: warning: The dataset holds"), lines
    assert not any("UserWarning" in x or ".py:" in x for x in lines), lines
    assert main(["eval", "--run", str(run), "--tasks", "stand", "--episodes", "1",
                 "--max-episode-steps", "3", "--no-progress"]) == 0
    assert warnings.formatwarning is shown  # Python's format is back for library callers


def test_names_from_a_config_cannot_escape_the_run(walker_data, tmp_path, capsys):
    run = tmp_path / "a" / "run"
    assert main(pretrain_args(walker_data, run, 1)) == 0
    cfg = json.loads((run / "config.json").read_text())
    for key, value in (("method", "../../../x"), ("dataset", str(walker_data / ".." / ".."))):
        (run / "config.json").write_text(json.dumps({**cfg, key: value}))
        assert main(["eval", "--run", str(run), "--episodes", "1", "--no-progress"]) == 1
        assert key in err(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a"]
    assert not (run / "eval").exists()


def test_report_with_wrong_value_types_is_an_error(walker_data, tmp_path, capsys):
    bad = tmp_path / "r.json"
    bad.write_text(json.dumps({"method": "srcp", "domain": "walker", "dataset": "d", "seed": 0,
                               "obs_type": "states", "n_inference": 1,
                               "returns": {"walk": "high"}}))
    assert main(["report", str(bad), "--out", str(tmp_path / "rep")]) == 1
    assert "r.json" in err(capsys)


def test_collect_with_a_bad_agent_writes_nothing(tmp_path, capsys):
    out = tmp_path / "d"
    assert main(collect_args("walker", out, agent="os:path")) == 1
    assert "not a class" in err(capsys)
    assert main(collect_args("walker", out, agent="os:nope")) == 1
    assert "Cannot import" in err(capsys)
    assert not (out / "collect.json").exists()
    assert main(collect_args("walker", out, episodes=1, steps=5)) == 0  # then it works


def test_a_killed_collects_temporary_is_removed(tmp_path):
    out = tmp_path / "d"
    assert main(collect_args("walker", out, episodes=1, steps=5)) == 0
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = out / "buffer" / f".20220101T000000_1_5.npz.{dead.pid}.tmp"
    stale.write_bytes(b"half")
    live = out / "buffer" / f".20220101T000000_2_5.npz.{os.getpid()}.tmp"
    live.write_bytes(b"being written")
    assert main(collect_args("walker", out, episodes=2, steps=5)) == 0
    assert not stale.exists() and live.exists()


def test_permission_errors_are_one_line(monkeypatch, tmp_path, capsys):
    import srcp_gym.datasets as datasets

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied", str(tmp_path / "pixels"))

    monkeypatch.setattr(datasets, "render_dataset", refuse)
    assert main(["render", "--domain", "walker", "--dataset", str(tmp_path)]) == 1
    text = err(capsys)
    assert "cannot write" in text and "--pixels-dir" in text


def test_render_elsewhere_leaves_the_dataset_untouched(tmp_path):
    data = tmp_path / "walker"
    assert main(collect_args("walker", data, episodes=1, steps=4)) == 0
    before = sorted(str(p.relative_to(data)) for p in data.rglob("*"))
    work = tmp_path / "work"
    assert main(["render", "--domain", "walker", "--dataset", str(data), "--image-size", "16",
                 "--render-quality", "fast", "--workers", "0", "--no-progress",
                 "--pixels-out", str(work)]) == 0
    assert sorted(str(p.relative_to(data)) for p in data.rglob("*")) == before
    from srcp_gym.datasets import load_dataset

    ds = load_dataset(data, "walker", "pixels", image_size=16, render_quality="fast",
                      work_dir=work)
    assert ds.sample(2, np.random.default_rng(0))["obs"].shape == (2, 9, 16, 16)


def test_a_second_render_of_the_same_store_is_told_who_holds_it(tmp_path, capsys):
    from srcp_gym.datasets.frames import default_settings, store_key, store_lock

    data = tmp_path / "walker"
    assert main(collect_args("walker", data, episodes=1, steps=4)) == 0
    key = store_key(default_settings("walker", 16, None, "fast"))
    (data / "pixels").mkdir()
    args = ["render", "--domain", "walker", "--dataset", str(data), "--image-size", "16",
            "--render-quality", "fast", "--workers", "0", "--no-progress"]
    with store_lock(data / "pixels" / f"{key}.lock"):
        assert main(args) == 1
        assert f"being rendered by pid {os.getpid()}" in err(capsys)
    assert main(args) == 0  # the holder is gone: the lock is taken over


def test_a_complete_store_is_read_while_another_process_holds_its_lock(tmp_path):
    """Runs sharing a rendered dataset start at once: only rendering takes the lock."""
    from srcp_gym.datasets import load_dataset
    from srcp_gym.datasets.frames import default_settings, store_key, store_lock

    data = tmp_path / "walker"
    assert main(collect_args("walker", data, episodes=1, steps=4)) == 0
    kw = dict(image_size=16, render_quality="fast", render=True, workers=0, progress=False)
    load_dataset(data, "walker", "pixels", **kw)
    key = store_key(default_settings("walker", 16, None, "fast"))
    with store_lock(data / "pixels" / f"{key}.lock"):
        ds = load_dataset(data, "walker", "pixels", **kw)
        assert ds.sample(2, np.random.default_rng(0))["obs"].shape == (2, 9, 16, 16)


@pytest.mark.slow
def test_render_workers_exit_when_the_parent_is_killed(tmp_path):
    data = tmp_path / "walker"
    assert main(collect_args("walker", data, episodes=4, steps=300)) == 0
    proc = subprocess.Popen(
        [sys.executable, "-m", "srcp_sb3", "render", "--domain", "walker", "--dataset",
         str(data), "--workers", "2", "--no-progress"],
        env={**os.environ, "MUJOCO_GL": "egl"}, stderr=subprocess.DEVNULL)
    children: set[int] = set()
    deadline = time.time() + 60
    while len(children) < 2 and time.time() < deadline:
        for task in Path(f"/proc/{proc.pid}/task").glob("*/children"):
            children |= {int(c) for c in task.read_text().split()}
        time.sleep(0.2)
    assert children, "no workers started"
    time.sleep(2)  # the workers are up and rendering
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.time() + 15
    while time.time() < deadline and any(Path(f"/proc/{c}").exists() and
                                         "Z" not in Path(f"/proc/{c}/stat").read_text().split()[2]
                                         for c in children):
        time.sleep(0.2)
    alive = [c for c in children if Path(f"/proc/{c}").exists()
             and Path(f"/proc/{c}/stat").read_text().split()[2] != "Z"]
    assert not alive, f"workers {alive} outlived their killed parent"


def test_ctrl_c_says_how_to_continue(monkeypatch, capsys):
    import srcp_sb3.runs as runs
    from srcp_sb3.cli import main

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(runs, "pretrain", interrupted)
    assert main(["pretrain", "--domain", "walker", "--dataset", "d", "--out", "r"]) == 130
    assert "interrupted; add --resume to continue" in capsys.readouterr().err


def test_a_second_pretrain_into_a_busy_run_folder_is_refused_in_one_line(
        tmp_path, capsys, walker_data):
    """Two runs into one --out used to both exit 0 and leave one's config beside the
    other's model; the holder of the folder's lock is named."""
    from srcp_gym.atomic import holder_lock
    from srcp_sb3.runs import LOCK, RunInUseError

    run = tmp_path / "run"
    run.mkdir()
    with holder_lock(run / LOCK, RunInUseError):  # as a running `srcp pretrain` holds it
        assert main(pretrain_args(walker_data, run, 3)) == 1
    err = capsys.readouterr().err.strip()
    assert "is being trained by pid" in err and "--resume" in err and "\n" not in err
    assert not (run / "config.json").exists()
    assert main(pretrain_args(walker_data, run, 3)) == 0  # the lock went with its holder


def test_a_run_that_fails_at_step_one_leaves_its_folder_usable(tmp_path, capsys, walker_data):
    """An infinite learning rate: one line (no traceback), and neither the corrected command
    nor --resume is blocked by a config.json of a run that never trained."""
    run = tmp_path / "run"
    bad = pretrain_args(walker_data, run, 3)
    bad[bad.index("--hyperparameters") + 1] = json.dumps({"z_dim": 4, "learning_rate": 1e308})
    assert main(bad) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("srcp pretrain: error: SRCP:") and "\n" not in err
    assert not (run / "config.json").exists()
    assert main(pretrain_args(walker_data, run, 3)) == 0


@pytest.mark.parametrize("command", [["collect", "--domain", "walker", "--episodes", "1"],
                                     ["eval", "--run", "somewhere"]])
def test_a_negative_seed_names_the_flag(command, capsys):
    with pytest.raises(SystemExit):
        main([*command, "--seed", "-1"])
    assert "argument --seed: must be a non-negative integer, got '-1'" in capsys.readouterr().err


def test_a_string_seed_in_config_json_names_the_file(walker_data, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(pretrain_args(walker_data, run, 1)) == 0
    cfg = json.loads((run / "config.json").read_text())
    (run / "config.json").write_text(json.dumps({**cfg, "seed": "zero"}))
    assert main(pretrain_args(walker_data, run, 2, "--resume")) == 1
    err = capsys.readouterr().err.strip()
    assert "config.json: seed must be a non-negative integer, got 'zero'" in err
    assert "\n" not in err


def test_collect_refuses_a_dataset_name_that_pretrain_would_refuse(tmp_path, capsys):
    assert main(collect_args("walker", tmp_path / "my data é", episodes=1, steps=5)) == 1
    assert "dataset name 'my data é' cannot be part of a file name" in capsys.readouterr().err
    assert not (tmp_path / "my data é").exists()


def test_render_refuses_a_dataset_name_that_pretrain_would_refuse(tmp_path, capsys):
    good = tmp_path / "good"
    assert main(collect_args("walker", good, episodes=1, steps=5)) == 0
    bad = good.rename(tmp_path / "my data é")
    assert main(["render", "--domain", "walker", "--dataset", str(bad), "--workers", "0",
                 "--no-progress"]) == 1
    assert "dataset name 'my data é' cannot be part of a file name" in capsys.readouterr().err
    assert not list(bad.glob("pixels*"))  # nothing rendered


@pytest.mark.parametrize("config, match", [
    ({"seed": True}, "seed must be a non-negative integer, got 'True'"),
    ({"seed": -3}, "seed must be a non-negative integer, got '-3'"),
    ({"episodes": [1, 2]}, "episodes must be an integer, got [1, 2]"),
    ({"no_progress": "yes"}, "no_progress must be true or false, got 'yes'"),
    ({"domain": "nowhere"}, "domain must be one of ["),
])
def test_a_bad_value_in_a_collect_config_names_its_key_and_writes_nothing(
        tmp_path, capsys, config, match):
    """{"seed": true} was taken as seed 1, and a bad seed left a collect.json that blocked
    the corrected command; {"episodes": [1, 2]} gave int()'s message without the key."""
    conf = tmp_path / "c.json"
    conf.write_text(json.dumps(config))
    out = tmp_path / "d"
    assert main([*collect_args("walker", out, episodes=1, steps=5), "--config", str(conf)]) == 1
    text = err(capsys).strip()
    assert f"c.json: {match}" in text and "\n" not in text
    assert not out.exists()
    assert main(collect_args("walker", out, episodes=1, steps=5)) == 0  # the fix just works


def test_a_good_config_still_converts_its_values(tmp_path, capsys):
    conf = tmp_path / "c.toml"
    conf.write_text('seed = 3\nepisodes = 1\nmax_episode_steps = "4"\n')
    out = tmp_path / "d"
    args = ["collect", "--domain", "walker", "--agent", "random", "--out", str(out),
            "--workers", "0", "--no-progress", "--config", str(conf)]
    assert main(args) == 0
    assert json.loads((out / "collect.json").read_text())["seed"] == 3


@pytest.mark.parametrize("flag, value, match", [
    ("--hyperparameters", {"z_dim": "8"}, "z_dim must be an integer ≥ 1, got '8'"),
    ("--hyperparameters", {"z_dim": 4, "learning_rate": "abc"},
     "learning_rate must be a number > 0, got 'abc'"),
    ("--hyperparameters", {"z_dim": 4, "sf_discount": 1.5},
     "sf_discount must be a number with 0 < x < 1, got 1.5"),
    ("--hyperparameters", {"z_dim": 4, "sf_discount": float("nan")},
     "sf_discount must be a number with 0 < x < 1, got nan"),
    ("--policy-kwargs", {"sf_hidden_dim": -8}, "sf_hidden_dim must be an integer ≥ 1, got -8"),
    ("--device", "tpu", "Unknown device 'tpu': use auto, cpu, cuda or cuda:N"),
])
def test_bad_settings_are_one_line(walker_data, tmp_path, capsys, flag, value, match):
    """They gave "'<' not supported…", 25-, 38- and 26-line tracebacks, or trained (1.5)."""
    from test_cli import TINY

    args = pretrain_args(walker_data, tmp_path / "run", 2)
    if flag == "--policy-kwargs":
        value = {**TINY, **value}
    args[args.index(flag) + 1] if flag in args else args.extend([flag, ""])
    args[args.index(flag) + 1] = value if isinstance(value, str) else json.dumps(value)
    assert main(args) == 1
    text = err(capsys).strip()
    assert match in text and "\n" not in text
    assert not (tmp_path / "run").exists()


def test_cuda_without_a_gpu_is_refused(walker_data, tmp_path, capsys):
    """--device cuda trained on the CPU, exited 0 and recorded "cuda"."""
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    args = pretrain_args(walker_data, tmp_path / "run", 2, "--device", "cuda")
    assert main(args) == 1
    text = err(capsys).strip()
    assert "no CUDA GPU" in text and "\n" not in text
    assert not (tmp_path / "run").exists()


def test_the_hint_for_an_unwritable_folder_names_only_flags_the_command_has(
        monkeypatch, tmp_path, capsys):
    """eval's hint named --out, which eval does not have."""
    import srcp_sb3.runs as runs

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied", str(tmp_path / "run" / "eval"))

    monkeypatch.setattr(runs, "evaluate_run", refuse)
    assert main(["eval", "--run", str(tmp_path / "run")]) == 1
    text = err(capsys).strip()
    assert "cannot write" in text and "--out" not in text and "--run" in text
    assert "\n" not in text


def test_the_saved_message_names_only_what_was_written(walker_data, tmp_path, capsys):
    """It named a checkpoints/ folder that a run shorter than --checkpoint-every never made."""
    run = tmp_path / "run"
    assert main(pretrain_args(walker_data, run, 2)) == 0  # checkpoints every 3
    assert not (run / "checkpoints").exists()
    assert f"Run saved in {run} (model.zip, progress.csv)." in capsys.readouterr().out
