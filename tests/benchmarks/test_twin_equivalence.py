"""Step-level equivalence with the SRCP authors' own agents (benchmarks/twin).

Needs the authors' code in its own venv (benchmarks/twin/README.md): skipped unless
SRCP_AUTHORS_SRC and SRCP_AUTHORS_PYTHON name it. Runs in float64, where rounding cannot
hide a difference (float32 is reported by ``python benchmarks/twin/equivalence.py``).
"""

from __future__ import annotations

import os
import pathlib
import sys

import pytest

TWIN = pathlib.Path(__file__).resolve().parents[2] / "benchmarks" / "twin"
SRC = os.environ.get("SRCP_AUTHORS_SRC", "")
PYTHON = os.environ.get("SRCP_AUTHORS_PYTHON", "")

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        not (SRC and PYTHON and os.path.isdir(os.path.join(SRC, "url_benchmark"))
             and os.access(PYTHON, os.X_OK)),
        reason="the authors' code is not set up (SRCP_AUTHORS_SRC / SRCP_AUTHORS_PYTHON, "
               "see benchmarks/twin/README.md)"),
]


@pytest.fixture(scope="module")
def equivalence():
    sys.path.insert(0, str(TWIN))
    try:
        import equivalence as module
    finally:
        sys.path.remove(str(TWIN))
    return module


@pytest.mark.parametrize("obs_type", ["states", "pixels"])
@pytest.mark.parametrize("agent", ["srcp", "hilp", "fb"])
def test_three_updates_match_the_authors(equivalence, agent, obs_type):
    sizes = equivalence.Sizes(hidden_dim=16, feature_dim=8, phi_hidden_dim=16,
                              backward_hidden_dim=16, z_dim=4, batch_size=6)
    r = equivalence.run_case(agent, obs_type, sizes, n_updates=3, dtype="float64")
    assert r["loss_max"] <= equivalence.LOSS_TOL["float64"], r["loss_worst"]
    assert r["param_max"] <= equivalence.PARAM_TOL["float64"], r["param_worst"]
