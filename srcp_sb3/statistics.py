"""Comparisons that say how sure they are: bootstrap intervals and probability of improvement.

``scores`` arrays are (seeds, tasks): one mean return per seed and task.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator

import numpy as np


def bootstrap_ci(values, n_boot: int = 10_000, confidence: float = 0.95,
                 seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of ``values`` (resampled with replacement)."""
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if v.size == 0:
        raise ValueError("bootstrap_ci needs at least one value")
    rng = np.random.default_rng(seed)
    means = v[rng.integers(v.size, size=(n_boot, v.size))].mean(axis=1)
    tail = 100 * (1 - confidence) / 2
    lo, hi = np.percentile(means, [tail, 100 - tail])
    return float(lo), float(hi)


def probability_of_improvement(x, y) -> float:
    """``mean_task P(X > Y) + ½·P(X = Y)`` over every pair of X's and Y's seeds (rliable's
    definition); x and y are (seeds, tasks) with the same tasks."""
    x, y = np.atleast_2d(np.asarray(x, float)), np.atleast_2d(np.asarray(y, float))
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"x has {x.shape[1]} tasks and y {y.shape[1]}")
    gt = (x[:, None, :] > y[None, :, :]).mean(axis=(0, 1))
    eq = (x[:, None, :] == y[None, :, :]).mean(axis=(0, 1))
    return float(np.mean(gt + 0.5 * eq))


def probability_of_improvement_ci(x, y, n_boot: int = 2_000, confidence: float = 0.95,
                                  seed: int = 0) -> tuple[float, float]:
    """Bootstrap interval of :func:`probability_of_improvement`, resampling each side's seeds."""
    x, y = np.atleast_2d(np.asarray(x, float)), np.atleast_2d(np.asarray(y, float))
    rng = np.random.default_rng(seed)
    draws = [probability_of_improvement(x[rng.integers(len(x), size=len(x))],
                                        y[rng.integers(len(y), size=len(y))])
             for _ in range(n_boot)]
    tail = 100 * (1 - confidence) / 2
    lo, hi = np.percentile(draws, [tail, 100 - tail])
    return float(lo), float(hi)


def compare(scores: dict[str, np.ndarray], reference: str) -> str:
    """Markdown: each method's average over tasks with its 95% bootstrap interval over seeds,
    and the probability that ``reference`` beats it."""
    lines = ["| method | average (95% CI over seeds) | seeds | "
             f"P({reference} > method) (95% CI) |", "| --- | --- | --- | --- |"]
    for method, s in scores.items():
        s = np.atleast_2d(np.asarray(s, float))
        avg = s.mean(axis=1)
        lo, hi = bootstrap_ci(avg)
        if method == reference or reference not in scores:
            p = "–"
        else:
            ref = scores[reference]
            plo, phi = probability_of_improvement_ci(ref, s)
            p = f"{probability_of_improvement(ref, s):.2f} ({plo:.2f}–{phi:.2f})"
        lines.append(f"| {method} | {avg.mean():.1f} ({lo:.1f}–{hi:.1f}) | {len(s)} | {p} |")
    return "\n".join(lines) + "\n"


# ----- aggregate metrics over tasks × seeds (rliable) ----------------------------------------
AGGREGATES = ("IQM", "mean", "median", "optimality gap")


def normalized_scores(table, max_returns: dict[tuple[str, str], float]
                      ) -> dict[str, np.ndarray]:
    """(seeds, tasks) arrays of return ÷ the task's maximum return, per method, over the
    (domain, task) columns every method has; ``table`` is :func:`~srcp_sb3.evaluation.aggregate`'s
    ``{method: {(domain, task): [per-seed mean]}}``. Methods with unequal seed counts on
    their tasks keep the smallest count (rliable needs a full matrix)."""
    keys = sorted(set.intersection(*(set(per) for per in table.values()))) if table else []
    if not keys:
        raise ValueError("No task is shared by every method: nothing to aggregate.")
    out = {}
    for method, per in table.items():
        n = min(len(per[k]) for k in keys)
        out[method] = np.array([[per[k][i] / max_returns[k] for k in keys] for i in range(n)])
    return out


def aggregate_metrics(scores: dict[str, np.ndarray], reps: int = 2000, seed: int = 0
                      ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """IQM, mean, median and optimality gap of each method's (seeds, tasks) normalised scores,
    with stratified-bootstrap 95% intervals (rliable): ``(points, intervals)``, points
    ``{method: (4,)}`` and intervals ``{method: (2, 4)}`` in :data:`AGGREGATES` order."""
    from rliable import library as rly
    from rliable import metrics

    def funcs(x):
        return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x),
                         metrics.aggregate_median(x), metrics.aggregate_optimality_gap(x)])

    with warnings.catch_warnings(), _seeded_global_numpy(seed):
        warnings.simplefilter("ignore", FutureWarning)  # arch deprecates rliable's RandomState
        return rly.get_interval_estimates(dict(scores), funcs, reps=reps,
                                          random_state=np.random.RandomState(seed))


@contextlib.contextmanager
def _seeded_global_numpy(seed: int) -> Iterator[None]:
    """rliable's ``StratifiedBootstrap`` resamples with the global ``np.random.choice``
    whatever ``random_state`` it is given: seed the global generator for the call, then put
    the caller's state back, so the same scores and seed give the same intervals."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def performance_profiles(scores: dict[str, np.ndarray], taus: np.ndarray, reps: int = 2000,
                         seed: int = 0) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Score distributions (share of runs scoring above τ, for each τ) with 95% intervals."""
    from rliable import library as rly

    with warnings.catch_warnings(), _seeded_global_numpy(seed):
        warnings.simplefilter("ignore", FutureWarning)
        return rly.create_performance_profile(dict(scores), taus, reps=reps)


def aggregate_table(scores: dict[str, np.ndarray], reference: str | None = None) -> str:
    """Markdown of :func:`aggregate_metrics`, and P(reference > method) from rliable."""
    points, cis = aggregate_metrics(scores)
    head = "| method | runs × tasks | " + " | ".join(AGGREGATES)
    lines = [head + (f" | P({reference} > method) |" if reference else " |"),
             "| --- " * (2 + len(AGGREGATES) + bool(reference)) + "|"]
    for method, s in scores.items():
        cells = [f"{points[method][i]:.3f} ({cis[method][0][i]:.3f}–{cis[method][1][i]:.3f})"
                 for i in range(len(AGGREGATES))]
        row = f"| {method} | {s.shape[0]} × {s.shape[1]} | " + " | ".join(cells)
        if reference:
            if method == reference or reference not in scores:
                row += " | –"
            else:
                from rliable import metrics

                p = metrics.probability_of_improvement(scores[reference], s)
                row += f" | {p:.2f}"
        lines.append(row + " |")
    return "\n".join(lines) + "\n"


def method_colors(methods) -> dict[str, tuple]:
    """One distinct colour per method (tab10 up to 10 methods, tab20 up to 20, then cycled)."""
    import matplotlib.pyplot as plt

    methods = list(methods)
    palette = plt.cm.tab10.colors if len(methods) <= 10 else plt.cm.tab20.colors
    return {m: palette[i % len(palette)] for i, m in enumerate(methods)}


def plot_performance_profiles(scores: dict[str, np.ndarray], path, note: str = ""):
    """rliable's performance-profile plot (share of runs above τ, with 95% bands)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rliable import plot_utils

    from srcp_gym.atomic import save_figure

    taus = np.linspace(0.0, 1.0, 101)
    profiles, cis = performance_profiles(scores, taus)
    fig, ax = plt.subplots(figsize=(5, 3.6))
    plot_utils.plot_performance_profiles(profiles, taus, performance_profile_cis=cis,
                                         colors=method_colors(scores),
                                         xlabel=r"normalised score $\tau$",
                                         ylabel=r"share of runs with score > $\tau$",
                                         labelsize=10, ticklabelsize=8, ax=ax)
    ax.legend(ax.get_lines()[:len(scores)], list(scores), fontsize=8)
    if note:
        fig.text(0.01, 0.01, note, fontsize=6)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return save_figure(fig, path)


def plot_aggregates(scores: dict[str, np.ndarray], path, note: str = ""):
    """Each method's :func:`aggregate_metrics` (IQM, mean, median, optimality gap) as a point
    with its stratified-bootstrap 95% interval, one panel per aggregate (rliable's figure)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from srcp_gym.atomic import save_figure

    points, cis = aggregate_metrics(scores)
    methods, colors = list(scores), method_colors(scores)
    fig, axes = plt.subplots(1, len(AGGREGATES), sharey=True,
                             figsize=(2.4 * len(AGGREGATES) + 1.2, 0.4 * len(methods) + 1.2))
    for k, (ax, name) in enumerate(zip(axes, AGGREGATES)):
        for y, m in enumerate(methods):
            lo, hi = cis[m][0][k], cis[m][1][k]
            ax.barh(y, hi - lo, left=lo, height=0.6, color=colors[m], alpha=0.75)
            ax.plot([points[m][k]] * 2, [y - 0.3, y + 0.3], color="k", lw=1.5)
        lo = min(cis[m][0][k] for m in methods)
        hi = max(cis[m][1][k] for m in methods)
        pad = max(0.1 * (hi - lo), 0.01)  # a point interval (one run a task) stays in view
        ax.set_xlim(lo - pad, hi + pad)
        ax.set_title(name, fontsize=10)
        ax.grid(axis="x", alpha=0.3)
        ax.tick_params(labelsize=8)
    axes[0].set_yticks(range(len(methods)), methods)
    axes[0].invert_yaxis()
    fig.supxlabel("normalised score (bars: 95% intervals)", fontsize=9)
    if note:
        fig.suptitle(note, fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)
