"""State coverage of a dataset: the share of a 2-D grid of a domain's key state variables that
its transitions visit, and a heatmap of the visited cells.

- point-mass maze: the (x, y) position, over the arena [-0.3, 0.3]²;
- walker: the root's x-velocity (``qvel[rootx]``) and the torso height.

Both are read from the stored state observations (ExORL's ``observation`` key), so a pixel
dataset's buffer works too.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import DatasetError
from .exorl import read_episode, scan_buffer


@dataclass(frozen=True)
class CoverageSpec:
    """Which observation entries span the grid, their names and ranges."""

    labels: tuple[str, str]
    indices: tuple[int, int]
    ranges: tuple[tuple[float, float], tuple[float, float]]


#: Observation layout: maze (position 2, velocity 2); walker (orientations 14, height 1,
#: velocity 9 with qvel = [rootz, rootx, rooty, ...]).
COVERAGE: dict[str, CoverageSpec] = {
    "point_mass_maze": CoverageSpec(("x", "y"), (0, 1), ((-0.3, 0.3), (-0.3, 0.3))),
    "walker": CoverageSpec(("root x-velocity", "torso height"), (16, 14),
                           ((-5.0, 10.0), (0.0, 1.5))),
}


def coverage_grid(points: np.ndarray, ranges, bins: int = 50) -> np.ndarray:
    """Visit counts of a ``bins × bins`` grid over ``ranges``; points outside are clipped into
    the border cells (a state beyond the range still counts as visiting its edge)."""
    points = np.asarray(points, np.float64)
    if points.ndim != 2 or points.shape[1] != 2:
        raise ValueError(f"points must be (N, 2), got shape {points.shape}")
    (x0, x1), (y0, y1) = ranges
    ix = np.clip(((points[:, 0] - x0) / (x1 - x0) * bins).astype(np.int64), 0, bins - 1)
    iy = np.clip(((points[:, 1] - y0) / (y1 - y0) * bins).astype(np.int64), 0, bins - 1)
    grid = np.zeros((bins, bins), np.int64)
    np.add.at(grid, (ix, iy), 1)
    return grid


def visited_share(grid: np.ndarray) -> float:
    """Share of the grid's cells visited at least once."""
    return float((np.asarray(grid) > 0).mean())


def spec_for(domain: str) -> CoverageSpec:
    if domain not in COVERAGE:
        raise ValueError(f"No coverage grid for {domain!r}; defined for {sorted(COVERAGE)}.")
    return COVERAGE[domain]


def dataset_points(buffer: str | os.PathLike, domain: str) -> np.ndarray:
    """The (N, 2) grid coordinates of every stored state of a buffer's episodes."""
    spec = spec_for(domain)
    files = scan_buffer(Path(buffer))
    if not files:
        raise DatasetError(f"No episode files in {buffer}.")
    cols = list(spec.indices)
    obs = [np.asarray(read_episode(f, ["observation"])["observation"]) for f in files]
    return np.concatenate([o[:, cols] for o in obs])


def dataset_coverage(buffer: str | os.PathLike, domain: str, bins: int = 50
                     ) -> tuple[float, np.ndarray]:
    """(visited share, visit-count grid) of a buffer on its domain's grid."""
    grid = coverage_grid(dataset_points(buffer, domain), spec_for(domain).ranges, bins)
    return visited_share(grid), grid


def plot_coverage(grids: dict[str, np.ndarray], domain: str, path: str | os.PathLike) -> Path:
    """One heatmap per dataset (log visit counts; white = never visited), side by side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..atomic import save_figure

    spec = spec_for(domain)
    n = len(grids)
    fig, axes = plt.subplots(1, n, figsize=(2.6 * n, 2.8), squeeze=False)
    (x0, x1), (y0, y1) = spec.ranges
    for ax, (name, grid) in zip(axes[0], grids.items(), strict=True):
        shown = np.where(grid > 0, np.log10(np.maximum(grid, 1)) + 1, np.nan)
        ax.imshow(shown.T, origin="lower", extent=(x0, x1, y0, y1), aspect="auto",
                  cmap="viridis")
        ax.set_title(f"{name}: {visited_share(grid):.1%}", fontsize=9)
        ax.set_xlabel(spec.labels[0], fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0][0].set_ylabel(spec.labels[1], fontsize=8)
    fig.suptitle(f"{domain}: visited cells of a {grids[next(iter(grids))].shape[0]}² grid "
                 "(colour: log10 visits)", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)
