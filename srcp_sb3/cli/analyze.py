"""``srcp analyze probe|value|budget``: the paper's analyses of a run, into <run>/analysis/."""

from __future__ import annotations

import argparse
from pathlib import Path

from srcp_gym.datasets.cli import SEED_HELP, non_negative_int

from ..constants import DEFAULT_EPISODES, DEFAULT_ROUNDS
from .config import Many


def add_parser(subparsers) -> dict[str, argparse.ArgumentParser]:
    """Add ``analyze``; return its analyses' parsers (which hold the flags) by name."""
    p = subparsers.add_parser("analyze", help="representation analyses: probe, value, budget",
                              description="The paper's analyses of a run; each writes JSON + "
                              "PNG into <run>/analysis/.")
    asub = p.add_subparsers(dest="analysis", metavar="ANALYSIS", required=True)
    analyses: dict[str, argparse.ArgumentParser] = {}
    a = analyses["analyze probe"] = asub.add_parser(
        "probe", help="linear probe of the frozen encoder onto physics states")
    a.add_argument("--run", required=True, action=Many,
                   help="run folder; several (`--run a b` or `--run a --run b`) share one figure")
    a.add_argument("--out", default=None, help="figure of every run's curve (default "
                   "<first run>/analysis/probe.png, or probe_compare.png for several runs)")
    a.add_argument("--iterations", type=int, default=1000)
    a.add_argument("--lr", type=float, default=1e-2)
    a.add_argument("--frames-per-episode", type=int, default=50)
    a.add_argument("--val-fraction", type=float, default=0.2,
                   help="share of episodes held out for validation")
    a.add_argument("--seed", type=non_negative_int, default=0, help=SEED_HELP)
    a.set_defaults(func=run_probe)

    a = analyses["analyze value"] = asub.add_parser(
        "value", help="Spearman of return with predicted reward and value")
    a.add_argument("--run", required=True)
    a.add_argument("--task", required=True)
    a.add_argument("--noise-scales", type=float, action=Many, default=[0.0, 0.2, 0.5, 1.0],
                   help="std of the Gaussian action noise added to the zero-shot policy")
    a.add_argument("--episodes", type=int, default=3, help="episodes per noise scale")
    a.add_argument("--random-episodes", type=int, default=None,
                   help="episodes of random actions (default: --episodes)")
    a.add_argument("--inference-transitions", type=int, default=None,
                   help="labelled transitions for the skill (default: the model's)")
    a.add_argument("--max-episode-steps", type=int, default=None)
    a.add_argument("--seed", type=non_negative_int, default=0, help=SEED_HELP)
    a.add_argument("--out", default=None, help="figure (default <run>/analysis/value_TASK.png)")
    a.set_defaults(func=run_value)

    a = analyses["analyze budget"] = asub.add_parser(
        "budget", help="zero-shot return against the inference budget")
    a.add_argument("--run", required=True)
    a.add_argument("--budgets", type=int, action=Many, default=[100, 1000, 5000, 10000, 20000])
    a.add_argument("--tasks", action=Many, default=["all"])
    a.add_argument("--episodes", type=int, default=DEFAULT_EPISODES)
    a.add_argument("--rounds", type=int, default=DEFAULT_ROUNDS)
    a.add_argument("--seed", type=non_negative_int, default=None,
                   help="random seed, a non-negative integer (default: the run's)")
    a.add_argument("--max-episode-steps", type=int, default=None)
    a.add_argument("--no-progress", action="store_true")
    a.add_argument("--out", default=None, help="figure (default <run>/analysis/budget.png)")
    a.set_defaults(func=run_budget)
    return analyses


def run_probe(args: argparse.Namespace) -> int:
    from ..analysis.probe import plot_probe_curves, probe_run

    results = []
    for run in args.run:
        r = probe_run(run, iterations=args.iterations, lr=args.lr,
                      frames_per_episode=args.frames_per_episode,
                      val_fraction=args.val_fraction, seed=args.seed)
        plot_probe_curves([r], Path(run) / "analysis" / "probe.png")
        print(f"{r['method']:>12} {run}: validation MSE {r['final_val_mse']:.4f} "
              f"({r['n_train']} train / {r['n_val']} validation frames)")
        results.append(r)
    out = Path(args.out) if args.out else Path(args.run[0]) / "analysis" / (
        "probe.png" if len(args.run) == 1 else "probe_compare.png")
    plot_probe_curves(results, out)
    print(f"Probe curves: {out}")
    return 0


def run_value(args: argparse.Namespace) -> int:
    from ..analysis.value import plot_value_analysis, value_analysis

    r = value_analysis(args.run, args.task, noise_scales=args.noise_scales,
                       episodes=args.episodes, random_episodes=args.random_episodes,
                       max_steps=args.max_episode_steps, seed=args.seed,
                       n_inference=args.inference_transitions)
    out = Path(args.out) if args.out else Path(args.run) / "analysis" / f"value_{args.task}.png"
    plot_value_analysis(r, out)

    def fmt(v: float | None) -> str:
        return "n/a" if v is None else f"{v:+.3f}"

    print(f"{len(r['trajectories'])} trajectories; Spearman with return: predicted reward "
          f"{fmt(r['spearman_reward'])}, predicted value {fmt(r['spearman_value'])}")
    if "note" in r:
        print(r["note"])
    print(f"Figure: {out}")
    return 0


def run_budget(args: argparse.Namespace) -> int:
    from ..analysis.budget import budget_study, plot_budget

    r = budget_study(args.run, args.budgets, tasks=args.tasks, n_episodes=args.episodes,
                     n_rounds=args.rounds, seed=args.seed,
                     max_episode_steps=args.max_episode_steps, progress_bar=not args.no_progress)
    out = Path(args.out) if args.out else Path(args.run) / "analysis" / "budget.png"
    plot_budget(r, out)
    for task, row in r["tasks"].items():
        cells = ", ".join(f"{b}: {m:.1f}" for b, m in zip(row["budgets"], row["mean"]))
        print(f"{task:>20}: {cells}")
    print(f"Figure: {out}")
    return 0
