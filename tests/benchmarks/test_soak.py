"""SRCP trains for many steps with flat memory and finite losses (benchmarks/soak.py)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_soak_memory_stays_flat_and_losses_finite(tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "soak.py"), "--steps", "1500",
                          "--every", "250", "--warmup", "500", "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    result = json.loads((tmp_path / "soak.json").read_text())
    assert result["ok"] and result["losses_finite"] and result["growth_after_warmup"] <= 0.05
    assert len(result["curve"]) == 7 and result["machine"]["torch_cpu_capability"]
    assert (tmp_path / "soak.png").stat().st_size > 0
