"""``srcp sweep``: a grid of runs (pretrain + eval), each a Ray task."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("sweep", help="a grid of runs (pretrain + eval), each a Ray task",
                              description="Expand the grid of a TOML/JSON sweep file (any "
                              "RunConfig field may be a list; [eval] holds the eval settings), "
                              "run each cell as a Ray task, resume unfinished cells, retry "
                              "failed ones, then write <out>/report/report.md. Needs pip "
                              "install 'srcp[sweep]'.")
    p.add_argument("spec", metavar="SWEEP.toml", help="the sweep file")
    p.add_argument("--out", default=None, help="sweep folder (default sweeps/<file stem>)")
    p.add_argument("--address", default=None,
                   help="Ray cluster address, e.g. auto (default: $RAY_ADDRESS, else a local "
                   "Ray on this machine's cores)")
    p.add_argument("--cpus-per-run", type=float, default=None, help="CPUs per cell (default 1)")
    p.add_argument("--gpus-per-run", type=float, default=None,
                   help="GPUs per cell; fractions share a GPU (default 0)")
    p.add_argument("--retries", type=int, default=None,
                   help="retries of a failed cell before it is reported (default 2)")
    p.add_argument("--no-progress", action="store_true", help="plain lines, no live table")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from ..sweep import format_summary, load_spec, run_sweep

    spec = load_spec(args.spec)
    opts = spec.options  # the [sweep] table; flags given on the command line win

    def pick(name: str, default):
        value = getattr(args, name)
        return value if value is not None else opts.get(name, default)

    result = run_sweep(spec, pick("out", f"sweeps/{Path(args.spec).stem}"),
                       address=pick("address", None),
                       cpus_per_run=float(pick("cpus_per_run", 1.0)),
                       gpus_per_run=float(pick("gpus_per_run", 0.0)),
                       retries=int(pick("retries", 2)), progress=not args.no_progress)
    print(format_summary(result))
    return 1 if result.count("failed") else 0
