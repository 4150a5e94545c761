"""Our own statistics (`compare()` and the benchmarks use them) against rliable's, and their
seeds: the same seed repeats an interval, another seed draws other resamples."""

import re

import numpy as np
import pytest

from srcp_sb3.statistics import (
    bootstrap_ci,
    compare,
    probability_of_improvement,
    probability_of_improvement_ci,
)

metrics = pytest.importorskip("rliable.metrics")

RNG = np.random.default_rng(0)
#: (x, y) pairs with unequal seed counts, ties, and x above y on some tasks only.
PAIRS = [
    (RNG.normal(0.6, 0.2, (5, 4)), RNG.normal(0.4, 0.2, (3, 4))),
    (RNG.integers(0, 4, (4, 3)).astype(float), RNG.integers(0, 4, (6, 3)).astype(float)),
    (np.array([[1.0, 0.0, 2.0], [3.0, 0.0, 2.0]]), np.array([[0.0, 0.0, 5.0]])),
]


@pytest.mark.parametrize("x, y", PAIRS)
def test_probability_of_improvement_is_rliables(x, y):
    ours = probability_of_improvement(x, y)
    assert ours == pytest.approx(metrics.probability_of_improvement(x, y), abs=1e-12)
    assert probability_of_improvement(y, x) == pytest.approx(1 - ours, abs=1e-12)


def test_a_method_better_everywhere_has_probability_one():
    worse = RNG.uniform(0, 1, (3, 4))
    better = worse.max() + RNG.uniform(0.1, 1, (5, 4))
    assert probability_of_improvement(better, worse) == 1.0
    assert probability_of_improvement(worse, better) == 0.0
    assert metrics.probability_of_improvement(better, worse) == 1.0  # the same direction
    assert probability_of_improvement_ci(better, worse) == (1.0, 1.0)


def _p_column(table: str) -> dict[str, str]:
    rows = [line.split("|")[1:-1] for line in table.splitlines()[2:]]
    return {cells[0].strip(): cells[3].strip() for cells in rows}


def test_compare_prints_rliables_probability_that_the_reference_wins():
    x, y = PAIRS[0]
    better = y.max() + RNG.uniform(0.1, 1, (2, 4))
    table = compare({"ref": x, "other": y, "worse": y - 10, "best": better}, "ref")
    p = _p_column(table)
    assert p["ref"] == "–"
    expected = metrics.probability_of_improvement(x, y)
    point, lo, hi = map(float, re.fullmatch(r"(\S+) \((\S+)–(\S+)\)", p["other"]).groups())
    assert point == pytest.approx(expected, abs=0.005) and lo <= point <= hi
    assert p["worse"].startswith("1.00") and p["best"].startswith("0.00")


def test_bootstrap_intervals_follow_their_seed():
    v = RNG.normal(0, 1, 7)
    assert bootstrap_ci(v, seed=3) == bootstrap_ci(v, seed=3)
    assert bootstrap_ci(v, seed=3) != bootstrap_ci(v, seed=4)
    x, y = PAIRS[0]
    first = probability_of_improvement_ci(x, y, n_boot=200, seed=3)
    assert probability_of_improvement_ci(x, y, n_boot=200, seed=3) == first
    assert probability_of_improvement_ci(x, y, n_boot=200, seed=4) != first
    lo, hi = first
    assert lo <= probability_of_improvement(x, y) <= hi


def test_bootstrap_ci_is_scipys_percentile_interval():
    from scipy.stats import bootstrap

    v = RNG.normal(0, 1, 20)
    ours = bootstrap_ci(v, n_boot=10_000, confidence=0.9)
    theirs = bootstrap((v,), np.mean, n_resamples=10_000, confidence_level=0.9,
                       method="percentile", random_state=1).confidence_interval
    # Both are 10k resamples of other draws: endpoints agree to about 0.02 (v's std is 1).
    np.testing.assert_allclose(ours, (theirs.low, theirs.high), atol=0.05)


def test_aggregate_intervals_and_profiles_follow_their_seed():
    from srcp_sb3.statistics import aggregate_metrics, performance_profiles

    scores = {"a": RNG.uniform(0, 1, (4, 3))}
    cis = [aggregate_metrics(scores, reps=200, seed=s)[1]["a"] for s in (0, 0, 1)]
    np.testing.assert_array_equal(cis[0], cis[1])
    assert not np.array_equal(cis[0], cis[2])
    taus = np.linspace(0, 1, 11)
    bands = [performance_profiles(scores, taus, reps=200, seed=s)[1]["a"] for s in (0, 0, 1)]
    np.testing.assert_array_equal(bands[0], bands[1])
    assert not np.array_equal(bands[0], bands[2])
