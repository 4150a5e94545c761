"""The evidence campaign: a queue of benchmark units that survives being cut off.

Each unit (a benchmark, a method, a seed, a budget) writes one small file,
``benchmarks/results/<benchmark>/<unit>.json`` (``benchmarks/results.py``), and is then done:
the queue skips every unit whose file exists. A unit's work (data, checkpoints, logs) lives
outside the work tree, under ``--work`` (``~/.cache/srcp/campaign``); a unit that was cut off
resumes from its last checkpoint, written at least every 10 minutes of training.

One unit at a time, on one core by default (``--cpus``), one torch thread::

    nohup python benchmarks/campaign.py --commit > ~/.cache/srcp/campaign/log 2>&1 &
    python benchmarks/campaign.py --list          # pending units, in order, with an ETA
    python benchmarks/campaign.py --only twin_states/fb_s1

Units that need a capability this machine lacks (native bf16) are skipped with a line.
"""

from __future__ import annotations

import os

# One thread per process before numpy / torch load their thread pools.
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import fnmatch  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE / "twin"))

import results  # noqa: E402

WORK = Path(os.environ.get("SRCP_CAMPAIGN_DIR", Path.home() / ".cache" / "srcp" / "campaign"))


@dataclass(frozen=True)
class Unit:
    """One queued run. ``run(work)`` trains and evaluates (resumably) and returns the record
    that becomes the unit's file; ``kind`` groups units whose times predict each other."""

    benchmark: str
    name: str
    kind: str
    estimate_s: float
    run: Callable[[Path], dict[str, Any]]
    needs: str | None = None  # "native_bf16": skipped on CPUs without it

    @property
    def key(self) -> str:
        return f"{self.benchmark}/{self.name}"

    @property
    def done(self) -> bool:
        return results.unit_path(self.benchmark, self.name).exists()


# --- (a) twin training runs on walker states ----------------------------------------------

TWIN_SEEDS = (0, 1, 2, 3, 4)


def _twin_states_args(work: Path) -> argparse.Namespace:
    import train

    # train.py's defaults are the benchmark; checkpoints every 250 steps (< 2 min of SRCP).
    args = train.build_parser().parse_args(
        ["--out", str(work / "twin_states"), "--checkpoint-every", "250"])
    return args


_DATASETS: dict[str, Any] = {}


def twin_states(method: str, seed: int) -> Unit:
    def run(work: Path) -> dict[str, Any]:
        import train

        args = _twin_states_args(work)
        if "twin_states" not in _DATASETS:
            _DATASETS["twin_states"] = train.prepare(args)
        dataset, data = _DATASETS["twin_states"]
        record = train.run_cell(args, dataset, data, method, seed, Path(args.out))
        folder = Path(args.out) / "runs" / f"{method}_s{seed}"
        episodes = {side: json.loads((folder / f"eval_{side}.json").read_text())["returns"]
                    for side in ("ours", "theirs")}
        return {**record, "episodes": episodes,
                "settings": {"data": f"walker random_skill, {args.episodes} episodes",
                             "precision": "fp32", "obs_type": "states"}}

    return Unit("twin_states", f"{method}_s{seed}", f"twin_states/{method}",
                {"srcp": 1500, "hilp": 700, "fb": 600}[method], run)


# --- the float64 step equivalence, once per CPU family --------------------------------------

def equivalence_unit() -> Unit:
    """``equivalence.py --dtype float64`` (6 cases, 3 updates) on this machine's CPU family:
    the unit is named for its torch CPU capability, so each family adds its own file."""
    import torch

    capability = torch.backends.cpu.get_cpu_capability()

    def run(work: Path) -> dict[str, Any]:
        import equivalence

        cases = []
        for agent in equivalence.AGENTS:
            for obs_type in equivalence.OBS_TYPES:
                r = equivalence.run_case(agent, obs_type, equivalence.Sizes(), 3, "float64")
                cases.append({k: r[k] for k in ("agent", "obs_type", "loss_max", "param_max",
                                                "loss_worst", "param_worst", "passed")})
        return {"capability": capability, "dtype": "float64", "updates": 3,
                "loss_tol": equivalence.LOSS_TOL["float64"],
                "param_tol": equivalence.PARAM_TOL["float64"], "cases": cases,
                "authors_versions": r["versions"]}

    return Unit("equivalence", f"float64_{capability}", "equivalence", 300, run)


def all_units() -> list[Unit]:
    """The queue, in order: this CPU family's equivalence check, then the twins seed by seed
    (so a partial campaign has every method)."""
    return [equivalence_unit(),
            *(twin_states(m, s) for s in TWIN_SEEDS for m in results.TWIN_METHODS)]


# --- the queue ----------------------------------------------------------------------------

def _timing_file(work: Path, unit: Unit) -> Path:
    return work / "timing" / f"{unit.benchmark}__{unit.name}.json"


def measured_seconds(work: Path, unit: Unit) -> float:
    """Wall seconds spent on ``unit`` so far, over every attempt."""
    path = _timing_file(work, unit)
    return json.loads(path.read_text())["seconds"] if path.exists() else 0.0


def eta_seconds(work: Path, units: list[Unit]) -> list[float]:
    """Each pending unit's expected remaining time: the mean measured time of the finished
    units of its kind, else its estimate; less what it has already run."""
    finished: dict[str, list[float]] = {}
    for u in all_units():
        if u.done:
            t = results.load_units(u.benchmark)[u.name].get("unit_seconds")
            if t:
                finished.setdefault(u.kind, []).append(t)
    out = []
    for u in units:
        times = finished.get(u.kind)
        full = sum(times) / len(times) if times else u.estimate_s
        out.append(max(full - measured_seconds(work, u), 0.1 * full))
    return out


def can_run(unit: Unit) -> str | None:
    """Why this machine cannot run ``unit`` (None: it can)."""
    if unit.needs == "native_bf16":
        from srcp_sb3.common.hardware import machine

        if not machine()["native_bf16_cpu"]:
            return "needs a CPU with native bf16 (AVX512-BF16 or AMX): bf16 is slow here"
    return None


def pending(only: list[str] | None = None) -> list[Unit]:
    units = [u for u in all_units() if not u.done]
    if only:
        units = [u for u in units if any(fnmatch.fnmatch(u.key, p) for p in only)]
    return units


def print_queue(work: Path, units: list[Unit]) -> None:
    etas = eta_seconds(work, units)
    total = 0.0
    for u, eta in zip(units, etas, strict=True):
        why = can_run(u)
        if why is None:
            total += eta
        ran = measured_seconds(work, u)
        note = f" (ran {ran / 60:.0f} min so far)" if ran else ""
        print(f"  {u.key:<32} {'skip: ' + why if why else f'~{eta / 60:.0f} min'}{note}")
    print(f"{len(units)} pending, ETA {total / 3600:.1f} h on this machine", flush=True)


def run_unit(work: Path, unit: Unit, commit: bool) -> Path:
    """Run one unit to its file; the wall time is recorded every minute, so a unit that is
    cut off keeps what it measured for the ETA."""
    from srcp_gym.atomic import write_json_atomic

    timing = _timing_file(work, unit)
    timing.parent.mkdir(parents=True, exist_ok=True)
    before, start = measured_seconds(work, unit), time.monotonic()
    stop = threading.Event()

    def tick() -> None:
        while not stop.wait(60):
            write_json_atomic(timing, {"seconds": before + time.monotonic() - start})

    threading.Thread(target=tick, daemon=True).start()
    try:
        record = unit.run(work)
    finally:
        stop.set()
        write_json_atomic(timing, {"seconds": before + time.monotonic() - start})
    record["unit_seconds"] = before + time.monotonic() - start
    path = results.write_unit(unit.benchmark, unit.name, record)
    print(f"done: {unit.key} in {record['unit_seconds'] / 60:.1f} min -> "
          f"{results.shown(path)}", flush=True)
    if commit:
        results.commit_unit(path)
    return path


def pin(cpus: int) -> str:
    """Keep the campaign (and its child processes) on the last ``cpus`` cores."""
    import torch

    torch.set_num_threads(1)
    if hasattr(os, "sched_setaffinity") and cpus < (os.cpu_count() or 1):
        cores = sorted(os.sched_getaffinity(0))[-cpus:]
        os.sched_setaffinity(0, cores)
        return f"cores {cores}"
    return "all cores"


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--list", action="store_true", help="print the pending units and stop")
    p.add_argument("--only", nargs="+", metavar="PATTERN",
                   help="units to run, as benchmark/unit glob patterns (twin_states/*_s1)")
    p.add_argument("--cpus", type=int, default=1, help="cores the campaign may use")
    p.add_argument("--commit", action="store_true", help="git commit each result file")
    p.add_argument("--work", type=Path, default=WORK,
                   help="data and checkpoints, outside the work tree")
    args = p.parse_args(argv)
    units = pending(args.only)
    print_queue(args.work, units)
    if args.list:
        return
    print(f"campaign on {pin(args.cpus)}, work in {args.work}", flush=True)
    for unit in units:
        why = can_run(unit)
        if why:
            print(f"skip: {unit.key}: {why}", flush=True)
            continue
        print(f"start: {unit.key}", flush=True)
        run_unit(args.work, unit, args.commit)
        print_queue(args.work, pending(args.only))


if __name__ == "__main__":
    main()
