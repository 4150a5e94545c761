"""The GPU check script must work before a GPU is there: its CPU dry run passes."""

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
@pytest.mark.timeout(960)  # the script's own limit (900 s) must fire first, with its output
def test_gpu_check_dry_run_on_cpu(tmp_path):
    out = subprocess.run(["bash", str(ROOT / "benchmarks" / "gpu_check.sh"), "--device", "cpu",
                          "--dry-run"], cwd=ROOT, capture_output=True, text=True,
                         env={**os.environ, "OUT": str(tmp_path)}, timeout=900)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert "hours_per_500k" in out.stdout and "SRCP/HILP time ratio" in out.stdout
    assert (tmp_path / "train_step.json").exists()
    assert "ms per env step" in out.stdout and (tmp_path / "collect_speed.json").exists()
