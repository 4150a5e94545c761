"""Inference-budget study: zero-shot return against the number of reward-labelled
transitions used to infer z (the paper's 100 to 20k transitions study)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import analysis_dir, pyplot, save_figure

BUDGET_FILE = "budget.json"


def budget_table(results: dict[int, dict[str, list[float]]]) -> dict[str, dict[str, list]]:
    """``{budget: {task: returns}}`` → ``{task: {budgets, mean, std, n}}``, budgets ascending."""
    budgets = sorted(results)
    tasks = sorted({t for r in results.values() for t in r})
    table = {}
    for task in tasks:
        have = [b for b in budgets if task in results[b]]
        table[task] = {"budgets": have,
                       "mean": [float(np.mean(results[b][task])) for b in have],
                       "std": [float(np.std(results[b][task])) for b in have],
                       "n": [len(results[b][task]) for b in have]}
    return table


def budget_study(run: str | os.PathLike, budgets: Sequence[int],
                 tasks: list[str] | None = None, **eval_kwargs: Any) -> dict[str, Any]:
    """``evaluate_run`` at each budget; writes ``<run>/analysis/budget.json``.

    ``eval_kwargs`` go to ``evaluate_run`` (episodes, rounds, seed, max_episode_steps...).
    """
    from srcp_gym.atomic import write_json_atomic
    from srcp_sb3.evaluation import ZeroShotResult
    from srcp_sb3.runs import RunConfig, evaluate_run

    if not budgets or any(int(b) != b or b < 1 for b in budgets):
        raise ValueError(f"Budgets must be positive integers, got {list(budgets)}.")
    cfg = RunConfig.load(run)
    per_budget, files = {}, {}
    for b in sorted(set(int(b) for b in budgets)):
        path = evaluate_run(run, tasks=tasks, n_inference=b, protocol="reward", **eval_kwargs)
        result = ZeroShotResult.load(path)
        wanted = set(tasks) if tasks and tasks != ["all"] else set(result.returns)
        per_budget[b] = {t: v for t, v in result.returns.items() if t in wanted}
        files[b] = str(path)
    out = {"run": str(run), "method": cfg.method, "domain": cfg.domain,
           "budgets": sorted(per_budget), "tasks": budget_table(per_budget),
           "eval_files": {str(b): f for b, f in files.items()}}
    write_json_atomic(analysis_dir(run) / BUDGET_FILE, out)
    return out


def plot_budget(result: dict[str, Any], out: str | os.PathLike) -> Path:
    """Mean return (± std over episodes) against the inference budget, one line per task."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for task, row in result["tasks"].items():
        mean, std = np.array(row["mean"]), np.array(row["std"])
        ax.plot(row["budgets"], mean, marker="o", label=task)
        ax.fill_between(row["budgets"], mean - std, mean + std, alpha=0.15)
    ax.set_xscale("log")
    budgets = result["budgets"]
    ax.set_xticks(budgets, [str(b) for b in budgets])  # the budgets run, not powers of 10
    ax.minorticks_off()
    ax.set_xlabel("labelled transitions for skill inference")
    ax.set_ylabel("episode return")
    ax.set_title(f"{result['method']} {result['domain']}: inference budget", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, out)
