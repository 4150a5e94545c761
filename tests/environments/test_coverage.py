"""Coverage grids: counts and shares on points whose answer is known, the domain layouts read
the right observation entries, and the heatmap is written."""

import numpy as np
import pytest

from srcp_gym.datasets.coverage import (
    coverage_grid,
    dataset_coverage,
    plot_coverage,
    spec_for,
    visited_share,
)


def test_grid_counts_and_share_by_hand():
    pts = np.array([[0.05, 0.05], [0.05, 0.06], [0.95, 0.95], [2.0, -1.0]])
    grid = coverage_grid(pts, ((0, 1), (0, 1)), bins=10)
    assert grid[0, 0] == 2 and grid[9, 9] == 1
    assert grid[9, 0] == 1  # out of range: clipped into the border cell
    assert grid.sum() == 4
    assert visited_share(grid) == pytest.approx(3 / 100)


def test_spread_points_cover_more_than_clustered_ones():
    rng = np.random.default_rng(0)
    spread = rng.uniform(-0.3, 0.3, (2000, 2))
    clustered = rng.normal(0, 0.01, (2000, 2))
    r = spec_for("point_mass_maze").ranges
    assert visited_share(coverage_grid(spread, r)) > 5 * visited_share(coverage_grid(clustered, r))


def test_bad_input_and_unknown_domain():
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        coverage_grid(np.zeros((3, 3)), ((0, 1), (0, 1)))
    with pytest.raises(ValueError, match="No coverage grid"):
        spec_for("cheetah")


def test_walker_indices_are_root_x_velocity_and_torso_height():
    from srcp_gym.env import SRCPEnv

    env = SRCPEnv("walker", obs_type="states")
    obs, _ = env.reset(seed=0)
    for _ in range(10):
        obs, *_ = env.step(np.ones(6, np.float32))
    p = env.domain.physics
    ix, ih = spec_for("walker").indices
    assert obs[ih] == pytest.approx(p.torso_height(), abs=1e-5)
    assert obs[ix] == pytest.approx(p.named.data.qvel["rootx"], abs=1e-5)


def test_dataset_coverage_and_picture(tmp_path):
    from srcp_gym.datasets.collect import collect

    data = tmp_path / "maze"
    collect("point_mass_maze", "random", 2, out=data, max_episode_steps=30, workers=0,
            progress=False)
    share, grid = dataset_coverage(data / "buffer", "point_mass_maze")
    assert grid.sum() == 2 * 31  # every stored state, the reset rows included
    assert 0 < share < 1
    out = plot_coverage({"random": grid, "again": grid}, "point_mass_maze", tmp_path / "c.png")
    assert out.stat().st_size > 1000
