"""A resumed run continues its per-step logs: every row up to the checkpoint it resumed
from is kept, the rows a killed run wrote after it are dropped (redone), none twice."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from fakes import TINY_ALGO, TINY_POLICY, make_env
from test_cli import collect_args, pretrain_args

from srcp_sb3 import SRCP
from srcp_sb3.cli import main
from srcp_sb3.report import read_progress
from srcp_sb3.runs import checkpoints


@pytest.fixture(scope="module")
def walker_data(tmp_path_factory):
    out = tmp_path_factory.mktemp("data") / "walker"
    assert main(collect_args("walker", out, episodes=2, steps=30)) == 0
    return out


def logged_steps(run) -> list[int]:
    return [int(s) for s in read_progress(run)["time/total_timesteps"]]


def tensorboard_steps(folder, tag="train/learning_rate") -> list[int]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(folder), purge_orphaned_data=True)
    acc.Reload()
    return [e.step for e in acc.Scalars(tag)]


def test_a_resume_appends_to_the_log(walker_data, tmp_path):
    """Train 6 steps, --resume to 12: the log held steps 7-12 only (SB3 opens it with "w"),
    and TensorBoard (via --hyperparameters) was not written at all."""
    run, tb = tmp_path / "run", tmp_path / "tb"
    hyper = json.dumps({"z_dim": 4, "tensorboard_log": str(tb)})

    def args(steps, *extra):
        a = pretrain_args(walker_data, run, steps, *extra)
        a[a.index("--hyperparameters") + 1] = hyper
        return a

    assert main(args(6)) == 0
    assert logged_steps(run) == list(range(1, 7))
    with (run / "progress.csv").open("a") as f:
        f.write("0.1,7")  # half a row, as a kill mid-write leaves
    assert main(args(12, "--resume")) == 0
    assert logged_steps(run) == list(range(1, 13))
    assert tensorboard_steps(tb) == list(range(1, 13))


def test_a_killed_run_resumes_its_log_from_the_checkpoint(walker_data, tmp_path):
    """SIGKILL after the checkpoint at 10 and rows past it, --resume to the end: the log held
    the killed run's later rows twice (or, before, lost the first segment)."""
    steps, every = 200, 10
    run = tmp_path / "killed"
    cmd = [sys.executable, "-m", "srcp_sb3", *pretrain_args(walker_data, run, steps)]
    cmd[cmd.index("--checkpoint-every") + 1] = str(every)
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env={**os.environ, "OMP_NUM_THREADS": "1"})
    deadline = time.monotonic() + 300

    def past_checkpoint() -> bool:
        done = checkpoints(run)
        return bool(done) and (run / "progress.csv").exists() and \
            max(logged_steps(run), default=0) > done[-1][0]

    while not past_checkpoint() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    at = checkpoints(run)[-1][0]
    assert at < max(logged_steps(run)) < steps, "not killed between a checkpoint and the end"
    resume = pretrain_args(walker_data, run, steps, "--resume")
    resume[resume.index("--checkpoint-every") + 1] = str(every)
    assert main(resume) == 0
    assert logged_steps(run) == list(range(4, steps + 1, 4))  # logged every steps // 50


def test_tensorboard_drops_what_a_killed_run_logged_after_its_checkpoint(tmp_path):
    """The Python API: a checkpoint at step 2, the run goes on to 4 and dies; the model
    loaded from the checkpoint and trained on logs 3-5, and TensorBoard shows each step once
    (it showed 3 and 4 twice)."""
    tb = tmp_path / "tb"
    model = SRCP("MlpPolicy", make_env(), seed=0, policy_kwargs=dict(TINY_POLICY),
                 tensorboard_log=str(tb), **TINY_ALGO)
    model.learn(2, log_interval=1)
    model.save(tmp_path / "ckpt")
    model.learn(2, log_interval=1, reset_num_timesteps=False)  # then killed
    model.logger.close()
    loaded = SRCP.load(tmp_path / "ckpt", env=make_env())
    loaded.learn(3, log_interval=1, reset_num_timesteps=False)
    loaded.logger.close()
    assert [p.name for p in tb.iterdir()] == ["SRCP_1"]
    assert tensorboard_steps(tb / "SRCP_1") == [1, 2, 3, 4, 5]
