"""Step-level equivalence with the SRCP authors' own agents (benchmarks/twin).

Needs the authors' code in its own venv (benchmarks/twin/README.md): skipped unless
SRCP_AUTHORS_SRC and SRCP_AUTHORS_PYTHON name it. Runs in float64, where rounding cannot
hide a difference (float32 is reported by ``python benchmarks/twin/equivalence.py``).
"""

from __future__ import annotations

import importlib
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


def _twin_module(name: str):
    sys.path.insert(0, str(TWIN))
    try:
        return importlib.import_module(name)
    finally:
        sys.path.remove(str(TWIN))


@pytest.fixture(scope="module")
def equivalence():
    return _twin_module("equivalence")


@pytest.mark.parametrize("obs_type", ["states", "pixels"])
@pytest.mark.parametrize("agent", ["srcp", "hilp", "fb"])
def test_three_updates_match_the_authors(equivalence, agent, obs_type):
    sizes = equivalence.Sizes(hidden_dim=16, feature_dim=8, phi_hidden_dim=16,
                              backward_hidden_dim=16, z_dim=4, batch_size=6)
    r = equivalence.run_case(agent, obs_type, sizes, n_updates=3, dtype="float64")
    assert r["loss_max"] <= equivalence.LOSS_TOL["float64"], r["loss_worst"]
    assert r["param_max"] <= equivalence.PARAM_TOL["float64"], r["param_worst"]


def test_a_case_is_the_same_computation_in_every_run_and_its_control_starts_beside_it(
        equivalence):
    # Both sides start from the authors' seeded initial weights: a long check can be rerun
    # and compared across machines. The control (ours nudged by 1e-15 from those weights)
    # stays at 0 when the nudge is 0, so it measures only what the nudge starts.
    sizes = equivalence.Sizes(hidden_dim=16, feature_dim=8, phi_hidden_dim=16,
                              backward_hidden_dim=16, z_dim=4, batch_size=6)
    runs = [equivalence.run_case("srcp", "states", sizes, n_updates=2, dtype="float64",
                                 control_nudge=nudge) for nudge in (0.0, 0.0, 1e-15)]
    assert runs[0]["rows"] == runs[1]["rows"]
    assert runs[0]["params_by_update"] == runs[1]["params_by_update"]
    assert all(v == 0.0 for _, per in runs[0]["control_by_update"] for v in per.values())
    nudged = [v for _, per in runs[2]["control_by_update"] for v in per.values()]
    assert 0.0 < max(nudged) < 1e-9  # far below the 1e-6 bound
    other_seed = equivalence.run_case("srcp", "states", sizes, n_updates=2, dtype="float64",
                                      seed=1)
    assert other_seed["rows"][0][3] != runs[0]["rows"][0][3]


@pytest.fixture(scope="module")
def train():
    return _twin_module("train")


def test_control_cell_changes_only_the_random_stream_and_cross_eval_maps_weights(train,
                                                                               tmp_path):
    import numpy as np

    from srcp_sb3.evaluation import ZeroShotResult

    args = train.build_parser().parse_args(["--smoke", "--out", str(tmp_path)])
    for k, v in train.SMOKE.items():
        setattr(args, k, v)
    dataset, data = train.prepare(args)
    cell = train.run_cell(args, dataset, data, "fb", 0, tmp_path)
    same = train.run_cell(args, dataset, data, "fb", 0, tmp_path, stream_seed=0)
    other = train.run_cell(args, dataset, data, "fb", 0, tmp_path, stream_seed=7)
    rows = {name: [{k: v for k, v in r.items() if k != "seconds"}
                   for r in train.read_rows(tmp_path / "runs" / name / "ours.csv")]
            for name in ("fb_s0", "fb_s0_stream0", "fb_s0_stream7")}
    # Our side of a twin cell is ours alone with the cell's stream: the authors' agent
    # beside it changes nothing; another stream changes the losses from the first update.
    assert rows["fb_s0"] == rows["fb_s0_stream0"] and same["ours"] == cell["ours"]
    assert rows["fb_s0_stream7"][0]["fb_loss"] != rows["fb_s0"][0]["fb_loss"]
    assert "theirs" not in other and other["stream_seed"] == 7
    record = train.cross_evaluate(args, dataset, data, "fb", 0, tmp_path)
    cells = record["cells"]
    assert set(cells) == {f"{c}_code_{w}_weights" for c in ("ours", "theirs")
                          for w in ("ours", "theirs")}
    # The same trained network infers the same skill under either side's code (FB's is
    # deterministic): the weights crossed over intact, both ways.
    for w in ("ours", "theirs"):
        for task, z in cells[f"ours_code_{w}_weights"]["skills"].items():
            np.testing.assert_allclose(z, cells[f"theirs_code_{w}_weights"]["skills"][task],
                                       rtol=1e-4, atol=1e-5)
    ours = ZeroShotResult.load(tmp_path / "runs" / "fb_s0" / "eval_ours.json")
    assert cells["ours_code_ours_weights"]["returns"] == {
        t: float(np.mean(v)) for t, v in ours.returns.items()}


def test_timing_control_moves_hilp_targets_as_the_authors_do(train, tmp_path):
    args = train.build_parser().parse_args(["--smoke", "--out", str(tmp_path)])
    for k, v in train.SMOKE.items():
        setattr(args, k, v)
    dataset, data = train.prepare(args)
    train.run_cell(args, dataset, data, "hilp", 0, tmp_path, stream_seed=0)
    timed = train.run_cell(args, dataset, data, "hilp", 0, tmp_path, authors_timing=True)
    assert timed["stream_seed"] == 0 and "targets move before the step" in timed[
        "authors_timing"][0]
    plain, moved = (train.read_rows(tmp_path / "runs" / f"hilp_s0_{name}" / "ours.csv")
                    for name in ("stream0", "authors_timing"))
    # Update 1 reads the initial targets either way; from update 2 on, φ's targets differ.
    assert plain[0]["phi_loss"] == moved[0]["phi_loss"]
    assert plain[1]["phi_loss"] != moved[1]["phi_loss"]
