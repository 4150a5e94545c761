"""``srcp saliency``: saliency pictures of one run, or several runs' attention side by side."""

from __future__ import annotations

import argparse

from srcp_gym.datasets.cli import SEED_HELP, non_negative_int

from .config import Many


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("saliency", help="saliency pictures (observation, mask, heatmap); "
                              "with several --run, their attention side by side on the same "
                              "frames")
    p.add_argument("--run", required=True, action=Many,
                   help="one run, or several (`--run a b` or `--run a --run b`; e.g. SRCP, "
                   "HILP, FB) to compare on the same frames")
    p.add_argument("--out", default="pics")
    p.add_argument("--frames", type=int, default=4)
    p.add_argument("--task", default=None, help="skill of this task (default: a random skill)")
    p.add_argument("--seed", type=non_negative_int, default=0, help=SEED_HELP)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from ..visualization import run_saliency

    out = run_saliency(args.run, args.out, frames=args.frames, task=args.task, seed=args.seed)
    print(f"Saliency grid: {out}")
    return 0
