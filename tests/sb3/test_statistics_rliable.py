"""rliable aggregates: IQM by hand, intervals around their points, monotone profiles, and the
report section (scores normalised by the task's maximum return)."""

import numpy as np
import pytest

from srcp_sb3.statistics import (
    AGGREGATES,
    aggregate_metrics,
    aggregate_table,
    normalized_scores,
    performance_profiles,
)


def test_iqm_of_a_known_array_is_the_middle_half_mean():
    # 2 runs × 4 tasks = 8 scores 0..7: the middle half (25%-75% trimmed) is 2, 3, 4, 5.
    scores = {"a": np.arange(8, dtype=float).reshape(2, 4) / 10}
    points, _ = aggregate_metrics(scores, reps=200)
    iqm, mean, median, gap = points["a"]
    assert iqm == pytest.approx(np.mean([0.2, 0.3, 0.4, 0.5]))
    assert mean == pytest.approx(0.35) and median == pytest.approx(0.35)
    assert gap == pytest.approx(np.mean(1 - np.arange(8) / 10))  # all below 1


def test_intervals_contain_their_point_estimates():
    rng = np.random.default_rng(0)
    scores = {m: rng.uniform(lo, lo + 0.4, (5, 4)) for m, lo in (("srcp", 0.3), ("hilp", 0.1))}
    points, cis = aggregate_metrics(scores, reps=500)
    for m in scores:
        assert cis[m].shape == (2, len(AGGREGATES))
        assert np.all(cis[m][0] <= points[m] + 1e-12) and np.all(points[m] <= cis[m][1] + 1e-12)
    text = aggregate_table(scores, "srcp")
    assert "| srcp | 5 × 4 |" in text and "P(srcp > method)" in text


def test_performance_profiles_are_monotone_non_increasing():
    rng = np.random.default_rng(1)
    scores = {"a": rng.uniform(0, 1, (4, 3)), "b": rng.uniform(0.2, 0.6, (4, 3))}
    taus = np.linspace(0, 1, 21)
    profiles, _ = performance_profiles(scores, taus, reps=100)
    for p in profiles.values():
        assert p[0] == pytest.approx(1.0) and np.all(np.diff(p) <= 1e-12)


def test_scores_are_normalised_by_the_maximum_return_over_shared_tasks():
    table = {"srcp": {("walker", "walk"): [500.0, 250.0], ("jaco", "reach"): [125.0, 50.0]},
             "fb": {("walker", "walk"): [1000.0], ("jaco", "reach"): [0.0]}}
    s = normalized_scores(table, {("walker", "walk"): 1000.0, ("jaco", "reach"): 250.0})
    np.testing.assert_allclose(s["srcp"], [[0.5, 0.5], [0.2, 0.25]])  # keys sorted: jaco first
    np.testing.assert_allclose(s["fb"], [[0.0, 1.0]])
    with pytest.raises(ValueError, match="No task is shared"):
        normalized_scores({"a": {("walker", "walk"): [1.0]}, "b": {("walker", "run"): [1.0]}},
                          {})


def test_report_has_the_aggregates_and_the_profiles(tmp_path):
    from srcp_sb3.evaluation import ZeroShotResult
    from srcp_sb3.report import write_report

    files = []
    for method, base in (("srcp", 400.0), ("hilp", 200.0)):
        for seed in range(3):
            r = ZeroShotResult(method=method, domain="walker", dataset="rnd", seed=seed,
                               obs_type="pixels", n_inference=100,
                               returns={t: [base + 10 * seed + i] for i, t in
                                        enumerate(("stand", "walk", "run", "flip"))})
            files.append(r.save(tmp_path / f"{method}_{seed}.json"))
    report = write_report(files, tmp_path / "rep")
    text = report.read_text()
    assert "## Aggregate metrics" in text and "| srcp | 3 × 4 |" in text
    assert "episode length × 1: walker 1000" in text
    assert (tmp_path / "rep" / "performance_profiles.png").stat().st_size > 1000


def test_report_without_a_shared_task_says_so(tmp_path):
    from srcp_sb3.evaluation import ZeroShotResult
    from srcp_sb3.report import write_report

    files = [ZeroShotResult(method=m, domain=d, dataset="rnd", seed=0, obs_type="states",
                            n_inference=100, returns={t: [1.0]}).save(tmp_path / f"{m}.json")
             for m, d, t in (("srcp", "walker", "walk"), ("hilp", "walker", "run"))]
    text = write_report(files, tmp_path / "rep").read_text()
    assert "Not computed: No task is shared by every method" in text


def test_performance_profiles_draw_more_methods_than_one_palette_has(tmp_path):
    from srcp_sb3.statistics import method_colors, plot_performance_profiles

    rng = np.random.default_rng(0)
    scores = {f"m{i}": rng.random((3, 4)) for i in range(14)}
    assert len(set(method_colors(scores).values())) == 14
    path = plot_performance_profiles(scores, tmp_path / "p.png")
    assert path.stat().st_size > 0
