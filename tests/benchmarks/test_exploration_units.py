"""The exploration benchmark as campaign units: a coverage unit keeps the visit counts its
figure is drawn from, a downstream unit lists the tasks its data has no reward for, and the
page renders both from the files."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

import campaign  # noqa: E402
import exploration  # noqa: E402
import results  # noqa: E402

from srcp_gym.datasets.coverage import dataset_coverage, visited_share  # noqa: E402


@pytest.fixture
def results_dir(tmp_path, monkeypatch):
    monkeypatch.setattr(results, "RESULTS", tmp_path / "results")
    monkeypatch.setitem(results._DRAW, "on", False)
    return tmp_path / "results"


def test_units_run_at_tiny_sizes_keep_the_counts_and_the_missing_rewards(tmp_path,
                                                                          monkeypatch):
    monkeypatch.setattr(exploration, "STEPS", 1000)  # one episode
    real_args = exploration.downstream_args

    def tiny(domain):
        ns = real_args(domain, train_steps=4, batch_size=4, eval_episodes=1, inference=20)
        ns.max_episode_steps, ns.checkpoint_every = 3, 2
        return ns

    monkeypatch.setattr(exploration, "downstream_args", tiny)
    work = tmp_path / "work"
    unit = exploration.coverage_unit(campaign.Unit, "walker", "random")
    record = unit.run(work)
    grid = exploration.decode_grid(record["visits"])
    share, direct = dataset_coverage(work / "exploration" / "data" / "walker" / "random"
                                     / "buffer", "walker", exploration.BINS)
    assert grid.shape == (exploration.BINS, exploration.BINS)
    np.testing.assert_array_equal(grid, direct)  # the file's counts are the buffer's
    assert record["share"] == share == visited_share(grid) and 0 < share < 1
    assert record["agent_options"] == {} and record["collect_seconds"] > 0

    run = exploration.downstream_unit(campaign.Unit, "point_mass_maze", "random", "hilp",
                                      0).run(work)
    tasks = {"reach_top_left", "reach_top_right", "reach_bottom_left", "reach_bottom_right"}
    # Every task is either evaluated or listed as having no reward in one random episode.
    assert set(run["returns"]) | set(run["no_reward_tasks"]) == tasks
    assert not set(run["returns"]) & set(run["no_reward_tasks"])
    assert all(len(e) == 1 for e in run["episodes"].values())
    assert (run["steps"], run["eval_episodes"]) == (4, 1)


def test_exploration_page_renders_coverage_figures_and_the_paired_data_effect(
        results_dir, tmp_path, monkeypatch):
    monkeypatch.setattr(results, "REPO", tmp_path)
    monkeypatch.setitem(results._DRAW, "on", True)
    (tmp_path / "docs" / "benchmarks").mkdir(parents=True)
    grid = np.zeros((exploration.BINS, exploration.BINS), int)
    grid[:5, :5] = 3  # 25 of 2500 cells
    results.write_unit("exploration", "coverage_walker_rnd", {
        "domain": "walker", "agent": "rnd", "steps": 1000, "bins": exploration.BINS,
        "share": visited_share(grid), "visits": exploration.encode_grid(grid),
        "collect_seconds": 20.0, "unit_seconds": 60.0,  # resumed: its last attempt 20 s
        "agent_options": exploration.ONLINE_SMALL})
    walker = ("stand", "walk", "run", "flip")
    for seed in (0, 1, 2):
        for data, base in (("rnd", 60.0), ("random_skill", 50.0)):
            results.write_unit("exploration", f"walker_{data}_srcp_s{seed}", {
                "domain": "walker", "data": data, "method": "srcp", "seed": seed,
                "steps": 3000, "batch_size": 256, "eval_episodes": 5,
                "inference_transitions": 10000, "no_reward_tasks": [], "train_seconds": 100.0,
                "returns": {t: base + seed for t in walker}})
    results.write_unit("exploration", "point_mass_maze_rnd_hilp_s0", {
        "domain": "point_mass_maze", "data": "rnd", "method": "hilp", "seed": 0, "steps": 3000,
        "batch_size": 256, "eval_episodes": 5, "inference_transitions": 10000,
        "no_reward_tasks": ["reach_bottom_right"], "train_seconds": 50.0,
        "returns": {"reach_top_left": 2.0, "reach_top_right": 0.0, "reach_bottom_left": 0.0}})
    text = results.render_exploration()
    assert "| rnd | … | 1.0% (60 s) |" in text  # maze not landed, walker 25/2500
    assert (tmp_path / "docs" / "benchmarks" / "exploration_coverage_walker.png").exists()
    assert "exploration_coverage_point_mass_maze.png" not in text
    assert "| rnd | SRCP | 61.0 ± 0.8 | 61.0 ± 0.8 | 61.0 ± 0.8 | 61.0 ± 0.8 | 61.0 | 3 | 100 |" \
        in text
    assert "SRCP on walker, rnd − random_skill data, paired by seed: 10.0 [10.0, 10.0] (n = 3)" \
        in text
    # A task without reward in the data is "–", and so is the average over the tasks.
    assert "| rnd | HILP | 2.0 ± 0.0 | 0.0 ± 0.0 | 0.0 ± 0.0 | – | – | 1 | 50 |" in text
    summary = results.render_readme_summary()
    assert "most coverage: walker rnd 1.0% (1 of 12 datasets); 7 of 24 downstream runs" in summary
