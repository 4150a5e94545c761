"""``srcp report``: results table, bar chart, learning curves and saliency of runs."""

from __future__ import annotations

import argparse


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("report", help="results table, bar chart, learning curves, saliency")
    p.add_argument("paths", nargs="+", help="run folders and/or result .json files")
    p.add_argument("--out", default="report")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from ..report import write_report

    report = write_report(args.paths, args.out)
    print(f"Report: {report}")
    return 0
