"""Comparisons that say how sure they are: bootstrap intervals and probability of improvement.

``scores`` arrays are (seeds, tasks): one mean return per seed and task.
"""

from __future__ import annotations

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
