"""The release: the wheel built from the sdist installs into a fresh venv and works there,
with no source tree on the path (package data, entry point, version, a training step)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
VERSION = re.search(r'^version = "(.+)"$', (ROOT / "pyproject.toml").read_text(), re.M)[1]
# A plain torch requirement would pull a multi-GB CUDA build: the CPU wheel goes in first.
TORCH = "torch==2.13.0"

SMOKE = """
import importlib.resources, sys
from pathlib import Path
import gymnasium as gym
import srcp_gym, srcp_sb3
from srcp_gym.datasets import collect, render_dataset
from srcp_sb3 import SRCP

for module in (srcp_gym, srcp_sb3):  # the installed copy, not a source tree
    assert "site-packages" in module.__file__, module.__file__
    assert (Path(module.__file__).parent / "py.typed").exists()
assert srcp_gym.__version__ == srcp_sb3.__version__ == sys.argv[1], srcp_gym.__version__
env = gym.make("SRCP/WalkerPixels-v0", render_quality="fast")
obs, _ = env.reset(seed=0)
assert obs.shape == (9, 64, 64), obs.shape
maze = gym.make("SRCP/PointMassMazePixels-v0", render_quality="fast")  # the shipped asset
maze.reset(seed=0)
collect("walker", "random_skill", episodes=1, max_episode_steps=30, progress=False)
render_dataset("random_skill", "walker", render_quality="fast", progress=False)
env = gym.make("SRCP/WalkerPixels-v0", dataset="random_skill", render_quality="fast")
model = SRCP("CnnPolicy", env, batch_size=4, seed=0).learn(1)
assert model._n_updates == 1
model.save("model")
assert SRCP.load("model", env=env).saved_by == sys.argv[1]
print("wheel ok")
"""


def run(cmd, **kw) -> subprocess.CompletedProcess:
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    assert proc.returncode == 0, f"{cmd}:\n{proc.stdout[-3000:]}\n{proc.stderr[-5000:]}"
    return proc


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_wheel_in_a_fresh_venv(tmp_path):
    dist = tmp_path / "dist"
    # sdist first, then the wheel from it: both must carry the package data.
    run([sys.executable, "-m", "build", "--outdir", dist, ROOT], cwd=ROOT)
    wheel = dist / f"srcp-{VERSION}-py3-none-any.whl"
    assert wheel.exists() and (dist / f"srcp-{VERSION}.tar.gz").exists()
    names = zipfile.ZipFile(wheel).namelist()
    for data in ("srcp_gym/assets/point_mass_maze.xml", "srcp_gym/py.typed",
                 "srcp_sb3/py.typed"):
        assert data in names, data

    venv = tmp_path / "venv"
    run([sys.executable, "-m", "venv", venv])
    python, pip = venv / "bin" / "python", [venv / "bin" / "python", "-m", "pip", "install",
                                            "-q"]
    run([*pip, TORCH])
    run([*pip, wheel])

    work = tmp_path / "work"  # outside the source tree, which is not on the path
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(MUJOCO_GL="egl", SRCP_DATA=str(work / "data"), OMP_NUM_THREADS="1",
               PATH=f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}")
    envs = run([venv / "bin" / "srcp", "envs"], cwd=work, env=env).stdout
    assert "SRCP/WalkerPixels-v0" in envs and "SRCP/PointMassMazeStates-v0" in envs
    out = run([python, "-c", SMOKE, VERSION], cwd=work, env=env, timeout=600).stdout
    assert "wheel ok" in out
