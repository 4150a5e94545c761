"""``srcp demo``: the end-to-end demo that ``make demo`` runs."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("demo", help="the end-to-end demo that `make demo` runs")
    p.add_argument("--out", default="demo_output", help="output folder (default: demo_output)")
    p.add_argument("--quick", action="store_true", help="tiny sizes (for tests)")
    p.add_argument("--keep-checkpoints", action="store_true",
                   help="keep the training checkpoints (default: only the final model, which "
                   "is all the rest of the demo needs)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from ..demo import run_demo

    report = run_demo(Path(args.out), quick=args.quick,
                      keep_checkpoints=args.keep_checkpoints)
    print(f"\nDemo report: {report}")
    return 0
