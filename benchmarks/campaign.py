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
    python benchmarks/campaign.py --commit --deadline 20:50   # on a machine that stops then

On a machine whose work folder goes with it, ``--deadline`` keeps the last hour for units
that finish in it, rather than starting one that would be lost half done.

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

import numpy as np  # noqa: E402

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
    waits: Callable[[], str | None] | None = None  # what must land first (None: nothing)
    #: Whether a landed record still meets the unit's protocol (None: any record does); one
    #: that does not is run again, and its new file replaces the old (git keeps that).
    current: Callable[[dict[str, Any]], bool] | None = None

    @property
    def key(self) -> str:
        return f"{self.benchmark}/{self.name}"

    @property
    def done(self) -> bool:
        path = results.unit_path(self.benchmark, self.name)
        if not path.exists():
            return False
        return self.current is None or self.current(json.loads(path.read_text()))


# --- (a) twin training runs on walker states ----------------------------------------------

TWIN_SEEDS = (0, 1, 2, 3, 4)
#: Five more seeds, each with its control cell (another stream), where seeds 0-4 left a
#: paired gap that the controls did not explain: FB's and HILP's kept one sign over seeds
#: 0-4 (both were gone at ten); SRCP's, which the authors' target timing accounts for, was
#: four of its five stream controls'.
EXTRA_SEEDS = {"fb": (5, 6, 7, 8, 9), "srcp": (5, 6, 7, 8, 9), "hilp": (5, 6, 7, 8, 9)}


def _twin_states_args(work: Path) -> argparse.Namespace:
    import train

    # train.py's defaults are the benchmark; checkpoints every 250 steps (< 2 min of SRCP).
    return train.build_parser().parse_args(
        ["--out", str(work / "twin_states"), "--checkpoint-every", "250"])


def _twin_states_settings(args: argparse.Namespace) -> dict[str, Any]:
    return {"data": f"walker random_skill, {args.episodes} episodes", "precision": "fp32",
            "obs_type": "states"}


_DATASETS: dict[str, Any] = {}


def twin_states(method: str, seed: int) -> Unit:
    def run(work: Path) -> dict[str, Any]:
        import train

        args = _twin_states_args(work)
        dataset, data = _cached("twin_states", lambda: train.prepare(args))
        record = train.run_cell(args, dataset, data, method, seed, Path(args.out))
        folder = Path(args.out) / "runs" / f"{method}_s{seed}"
        evals = {side: json.loads((folder / f"eval_{side}.json").read_text())
                 for side in ("ours", "theirs")}
        # The inferred skills too: whether the sides differ in inference or in acting.
        return {**record, "episodes": {k: e["returns"] for k, e in evals.items()},
                "skills": {k: e["meta"]["skills"] for k, e in evals.items()},
                "settings": _twin_states_settings(args)}

    return Unit("twin_states", f"{method}_s{seed}", f"twin_states/{method}",
                {"srcp": 1500, "hilp": 700, "fb": 600}[method], run)


def twin_cross(method: str, seed: int) -> Unit:
    """A finished twin cell's 2 × 2: each side's code with each side's trained weights."""
    def run(work: Path) -> dict[str, Any]:
        import train

        args = _twin_states_args(work)
        dataset, data = _cached("twin_states", lambda: train.prepare(args))
        record = train.cross_evaluate(args, dataset, data, method, seed, Path(args.out))
        return {**record, "settings": _twin_states_settings(args)}

    return Unit("twin_cross", f"{method}_s{seed}", f"twin_cross/{method}",
                {"srcp": 600, "hilp": 300, "fb": 300}[method], run)


def _twin_control_unit(benchmark: str, method: str, seed: int, estimate_s: float,
                       **control: Any) -> Unit:
    """Ours alone on a twin cell's batches and initial weights, one thing changed
    (``train.run_cell``'s ``stream_seed`` or ``authors_timing``)."""
    def run(work: Path) -> dict[str, Any]:
        import train

        args = _twin_states_args(work)
        dataset, data = _cached("twin_states", lambda: train.prepare(args))
        kwargs = dict(control)
        if kwargs.get("stream_seed") == "offset":  # train.py owns the offset
            kwargs["stream_seed"] = seed + train.STREAM_OFFSET
        record = train.run_cell(args, dataset, data, method, seed, Path(args.out), **kwargs)
        return {**record, "settings": _twin_states_settings(args)}

    return Unit(benchmark, f"{method}_s{seed}", f"{benchmark}/{method}", estimate_s, run)


def twin_control(method: str, seed: int) -> Unit:
    """Another random stream: the spread that the random draws alone put into a paired
    difference."""
    return _twin_control_unit("twin_control", method, seed,
                              {"srcp": 700, "hilp": 300, "fb": 250}[method],
                              stream_seed="offset")


def twin_timing(method: str, seed: int) -> Unit:
    """The same stream, the feature learners' targets moved as the authors' code moves
    them: that deviation's share."""
    return _twin_control_unit("twin_timing", method, seed, {"srcp": 700, "hilp": 300}[method],
                              authors_timing=True)


def twin_weights(method: str, seed: int) -> Unit:
    """How far apart the trained networks of a cell and of its controls are (seconds)."""
    def run(work: Path) -> dict[str, Any]:
        import train

        args = _twin_states_args(work)
        return {"method": method, "seed": seed, "steps": args.steps,
                "relative_distance": train.weight_distances(args, method, seed,
                                                            Path(args.out))}

    def waits() -> str | None:
        wanted = ["twin_states", "twin_control",
                  *(["twin_timing"] if method in TIMED_METHODS else [])]
        missing = [b for b in wanted if f"{method}_s{seed}" not in results.load_units(b)]
        return f"waits for {', '.join(f'{b}/{method}_s{seed}' for b in missing)}" if missing \
            else None

    return Unit("twin_weights", f"{method}_s{seed}", "twin_weights", 10, run, waits=waits)


#: The methods whose feature learner has targets (FB's targets move after its step in both).
TIMED_METHODS = ("srcp", "hilp")


# --- the float64 step equivalence, once per CPU family --------------------------------------

EQUIVALENCE_UPDATES = 3


def _check_settings() -> dict[str, Any]:
    """What every float64 equivalence unit records of its check."""
    import equivalence

    return {"dtype": "float64", "updates": EQUIVALENCE_UPDATES,
            "loss_tol": equivalence.LOSS_TOL["float64"],
            "param_tol": equivalence.PARAM_TOL["float64"]}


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
                r = equivalence.run_case(agent, obs_type, equivalence.Sizes(),
                                         EQUIVALENCE_UPDATES, "float64")
                cases.append(equivalence.case_record(r))
        return {"capability": capability, **_check_settings(), "cases": cases,
                "authors_versions": r["versions"]}

    return Unit("equivalence", f"float64_{capability}", "equivalence", 300, run)


#: The throughput unit's sizes: the script's default steps, rounds alternating both sides.
THROUGHPUT_STEPS, THROUGHPUT_ROUNDS = 300, 3


def env_throughput_unit() -> Unit:
    """``env_throughput.py`` on this machine's CPU family (named for its torch capability):
    our pixel envs' frames per second against raw dm_control, every domain and look."""
    import torch

    capability = torch.backends.cpu.get_cpu_capability()

    def run(work: Path) -> dict[str, Any]:
        import env_throughput

        return {"capability": capability, "gl": os.environ.get("MUJOCO_GL"),
                "rows": env_throughput.measure(["walker", "cheetah", "quadruped"],
                                               ["default", "fast"], THROUGHPUT_STEPS,
                                               THROUGHPUT_ROUNDS)}

    return Unit("env_throughput", capability, "env_throughput", 240, run)


#: The speed unit's sizes (``train_step.py``): the authors' full-size pixel networks.
SPEED_METHODS, SPEED_BATCHES = ("srcp", "hilp", "fb"), (64, 256)
SPEED_STEPS, SPEED_WARMUP, SPEED_ROUNDS = 3, 1, 2


def _train_step(work: Path, tag: str, argv: list[str], authors: bool) -> dict[str, Any]:
    """``train_step.py`` with ``argv`` (one thread), beside the authors' agents where
    ``authors`` (it times them on pixels only); its JSON record."""
    import train_step

    if authors and not all(os.environ.get(k) for k in ("SRCP_AUTHORS_PYTHON",
                                                        "SRCP_AUTHORS_SRC")):
        raise SystemExit("this unit times the authors' agents beside ours: set "
                         "SRCP_AUTHORS_PYTHON and SRCP_AUTHORS_SRC "
                         "(benchmarks/twin/setup_authors.sh)")
    out = work / f"{tag}.json"
    train_step.main([*argv, "--threads", "1", "--json", str(out)])
    return json.loads(out.read_text())


def speed_unit(precision: str = "fp32") -> Unit:
    """``train_step.py`` beside the authors' agents on this CPU family, one thread: our
    update time in ``precision`` against theirs in fp32, rounds alternating the sides."""
    import torch

    capability = torch.backends.cpu.get_cpu_capability()

    def run(work: Path) -> dict[str, Any]:
        record = _train_step(
            work, f"speed_{capability}_{precision}",
            ["--methods", *SPEED_METHODS, "--batch-sizes", *map(str, SPEED_BATCHES),
             "--steps", str(SPEED_STEPS), "--warmup", str(SPEED_WARMUP), "--rounds",
             str(SPEED_ROUNDS), "--precision", precision], authors=True)
        return {"capability": capability, "precision": precision, "threads": 1,
                "steps": SPEED_STEPS, "warmup": SPEED_WARMUP, "rounds": SPEED_ROUNDS,
                "ours": record["ours"], "authors": record["authors"]}

    name = capability + ("" if precision == "fp32" else f"_{precision}")
    return Unit("speed", name, f"speed/{precision}", 900, run,
                needs="native_bf16" if precision == "bf16" else None)


ROOFLINE_BATCH = 64


def roofline_unit() -> Unit:
    """FLOPs of one update on both sides (one counting rule, ``flops.py``), this CPU
    family's measured fp32 peak, the share of it each side's step reaches, and one SRCP
    step's top ops (``train_step.py --roofline --profile``, pixels, one thread)."""
    import torch

    capability = torch.backends.cpu.get_cpu_capability()

    def run(work: Path) -> dict[str, Any]:
        record = _train_step(
            work, f"roofline_{capability}",
            ["--methods", *SPEED_METHODS, "--batch-sizes", str(ROOFLINE_BATCH), "--steps",
             str(SPEED_STEPS), "--warmup", str(SPEED_WARMUP), "--roofline", "--profile"],
            authors=True)
        return {"capability": capability, "batch": ROOFLINE_BATCH, "threads": 1,
                "steps": SPEED_STEPS, "ours": record["ours"], "authors": record["authors"]}

    return Unit("roofline", capability, "roofline", 600, run)


#: The state path at zero_shot_small's sizes: batch 256, its 256-wide networks.
STATE_PATH_BATCH, STATE_PATH_STEPS, STATE_PATH_ROUNDS = 256, 10, 2
STATE_PATH_TARGET = 1.5  # SRCP's step within 1.5× HILP's


def state_path_unit() -> Unit:
    """Our SRCP, HILP and FB per step on states (``train_step.py --obs-type states
    --roofline``, one thread, rounds alternating), with each step's FLOPs."""
    import torch

    capability = torch.backends.cpu.get_cpu_capability()

    def run(work: Path) -> dict[str, Any]:
        record = _train_step(
            work, f"state_path_{capability}",
            ["--obs-type", "states", "--methods", *SPEED_METHODS, "--batch-sizes",
             str(STATE_PATH_BATCH), "--steps", str(STATE_PATH_STEPS), "--warmup", "2",
             "--rounds", str(STATE_PATH_ROUNDS), "--roofline"], authors=False)
        return {"capability": capability, "batch": STATE_PATH_BATCH, "threads": 1,
                "steps": STATE_PATH_STEPS, "rounds": STATE_PATH_ROUNDS, "ours": record["ours"]}

    return Unit("state_path", capability, "state_path", 240, run)


def soak_unit() -> Unit:
    """``soak.py`` (10k tiny SRCP pixel steps) in its own process, so that the resident
    memory it samples is the training's alone, on this CPU family."""
    import subprocess

    import torch

    capability = torch.backends.cpu.get_cpu_capability()

    def run(work: Path) -> dict[str, Any]:
        out = work / "soak"
        subprocess.run([sys.executable, str(HERE / "soak.py"), "--out", str(out)], check=False)
        record = json.loads((out / "soak.json").read_text())  # absent only if it crashed
        return {**record, "capability": capability}

    return Unit("soak", capability, "soak", 420, run)


COMPILE_RUNS = {"pixels": ("64", "3", "1"), "states": ("256", "10", "2")}  # batch, steps, warmup
COMPILE_ROUNDS = 2


def compile_unit() -> Unit:
    """``SRCP(compile=True)`` against eager on this CPU family (``train_step.py --compile``):
    SRCP and HILP on pixels and on states, one thread, 2 rounds; the first compiled step is
    the compile."""
    import torch

    capability = torch.backends.cpu.get_cpu_capability()

    def run(work: Path) -> dict[str, Any]:
        ours = {}
        for obs, (batch, steps, warmup) in COMPILE_RUNS.items():
            ours[obs] = _train_step(
                work, f"compile_{capability}_{obs}",
                ["--obs-type", obs, "--methods", "srcp", "hilp", "--batch-sizes", batch,
                 "--steps", steps, "--warmup", warmup, "--rounds", str(COMPILE_ROUNDS),
                 "--compile"],
                authors=False)["ours"]
        return {"capability": capability, "threads": 1, "rounds": COMPILE_ROUNDS, "ours": ours}

    return Unit("compile", capability, "compile", 420, run)


MODEL_SIZE_METHODS = ("srcp", "hilp", "fb")


def model_size_unit() -> Unit:
    """The bytes of a full-size walker pixel model file (the authors' networks), with and
    without the optimisers' states, after one update (Adam's states exist from then on),
    beside the bytes of the networks' tensors (the target copies included)."""
    def run(work: Path) -> dict[str, Any]:
        import torch
        from stable_baselines3.common.logger import configure
        from train_step import SyntheticPixels, method_kwargs

        from srcp_sb3 import SRCP

        folder = work / "model_size"
        folder.mkdir(parents=True, exist_ok=True)
        rows = []
        for method in MODEL_SIZE_METHODS:
            model = SRCP("CnnPolicy", None, dataset=SyntheticPixels(), batch_size=8, seed=0,
                         device="cpu", **method_kwargs(method))
            model.set_logger(configure(None, []))
            model.train(gradient_steps=1, batch_size=8)
            row: dict[str, Any] = {"method": method, "network_bytes": sum(
                t.numel() * t.element_size() for t in model.policy.state_dict().values()
                if isinstance(t, torch.Tensor))}
            for key, include in (("file_bytes", True), ("inference_file_bytes", False)):
                path = folder / f"{method}_{key}.zip"
                t = time.perf_counter()
                model.save(path, include_optimizer=include)
                row[key.replace("bytes", "save_s")] = time.perf_counter() - t
                row[key] = path.stat().st_size
                path.unlink()  # HILP's is 1.5 GB
            rows.append(row)
        return {"observations": "walker pixels, 9×64×64", "rows": rows}

    return Unit("model_size", "pixels", "model_size", 120, run)


#: Kernels every x86-64 CPU runs (torch's scalar ATen kernels, MKL and oneDNN at SSE4), set
#: before torch loads, on both sides: another summation order than the host family's own.
PORTABLE_KERNELS = {"ATEN_CPU_CAPABILITY": "default", "MKL_ENABLE_INSTRUCTIONS": "SSE4_2",
                    "ONEDNN_MAX_CPU_ISA": "SSE41"}


def portable_equivalence_unit() -> Unit:
    """The same check with :data:`PORTABLE_KERNELS` on this machine: whether the agreement
    holds when every kernel sums in another order (where the AVX-512 failure came from)."""
    import subprocess

    import torch

    host = torch.backends.cpu.get_cpu_capability()

    def run(work: Path) -> dict[str, Any]:
        out = work / "equivalence_portable.json"
        subprocess.run([sys.executable, str(HERE / "twin" / "equivalence.py"), "--dtype",
                        "float64", "--updates", str(EQUIVALENCE_UPDATES), "--json", str(out)],
                       check=False, env={**os.environ, **PORTABLE_KERNELS})
        record = json.loads(out.read_text())  # absent only if the check crashed
        out.unlink()
        return {**record, "host_capability": host, "kernels": PORTABLE_KERNELS,
                **_check_settings()}

    return Unit("equivalence", f"float64_portable_on_{host}", "equivalence", 120, run)


#: The long float64 check: updates, and every how many the parameters are compared.
LONG_UPDATES, LONG_RECORD_EVERY = 1000, 50
LONG_NUDGE = 1e-15  # the control's relative change of every initial weight


def _state_twin_sizes() -> Any:
    """The state twins' sizes: ``train.py``'s default width and batch."""
    import train

    defaults = train.build_parser().parse_args([])
    return train.sizes(defaults.width, defaults.batch_size)


def equivalence_long_unit() -> Unit:
    """``equivalence.py --dtype float64`` on states at the state twins' sizes (``train.py``'s
    width and batch) for :data:`LONG_UPDATES` updates, with its control beside it: ours
    again from the same initial weights nudged by :data:`LONG_NUDGE`, on the same batches
    and draws. The float32 twins part within a few hundred steps; this asks whether the
    computation itself stays the same that long, so a paired gap can only come from
    rounding and the random draws; where the sides part, the control says whether this very
    trajectory amplifies a rounding-sized difference as fast."""
    import torch

    capability = torch.backends.cpu.get_cpu_capability()

    def run(work: Path) -> dict[str, Any]:
        import equivalence

        sizes = _state_twin_sizes()
        cases = []
        for agent in equivalence.AGENTS:
            r = equivalence.run_case(agent, "states", sizes, LONG_UPDATES, "float64",
                                     record_every=LONG_RECORD_EVERY, control_nudge=LONG_NUDGE)
            cases.append({**{k: r[k] for k in ("agent", "obs_type", "loss_max", "param_max",
                                               "loss_worst", "param_worst", "passed")},
                          "param_max_by_update": {str(u): max(d for d, _ in per)
                                                  for u, per in r["params_by_update"]},
                          "control_max_by_update": {str(u): max(per.values())
                                                    for u, per in r["control_by_update"]}})
        return {"capability": capability, "dtype": "float64", "updates": LONG_UPDATES,
                "record_every": LONG_RECORD_EVERY, "sizes": vars(sizes), "nudge": LONG_NUDGE,
                "init_seed": r["seed"], "loss_tol": equivalence.LOSS_TOL["float64"],
                "param_tol": equivalence.PARAM_TOL["float64"], "cases": cases,
                "authors_versions": r["versions"]}

    return Unit("equivalence_long", f"float64_{capability}", "equivalence_long", 1800, run)


# --- (b) pixel twins with evaluation -------------------------------------------------------

PIXEL_TWIN_SEEDS = (0, 1, 2)


def _loss_curve_args(work: Path, seed: int, precision: str,
                     authors_timing: bool = False) -> argparse.Namespace:
    import loss_curves

    extra = (["--ours-only", "--precision", precision] if precision != "fp32" or authors_timing
             else []) + (["--authors-timing"] if authors_timing else [])
    return loss_curves.build_parser().parse_args(
        ["--data", str(work / "twin_pixels"), "--out", str(work / "twin_pixels" / "runs"),
         "--seeds", str(seed), *extra])


def _cached(key: str, make: Callable[[], Any]) -> Any:
    if key not in _DATASETS:
        _DATASETS[key] = make()
    return _DATASETS[key]


def same_batches(first: dict[str, float], twin: dict[str, Any] | None) -> dict[str, Any]:
    """Whether an ours-only run trained on its fp32 twin unit's batches: its first update's
    losses in fp32 against that unit's first row (equal to float32 rounding only with the
    same data, first batch and initial weights; another machine may have collected other
    data)."""
    from equivalence import LOSS_TOL

    if twin is None:
        return {"holds": False, "why": "no fp32 twin unit of this seed"}
    theirs = twin["losses_at"]["ours"]["1"]
    rel = max(abs(first[c] - theirs[c]) / max(abs(theirs[c]), 1e-12) for c in first)
    return {"fp32_unit": twin["unit"], "max_rel": rel, "tolerance": LOSS_TOL["float32"],
            "holds": bool(rel <= LOSS_TOL["float32"])}


def twin_pixels(seed: int, precision: str = "fp32", authors_timing: bool = False) -> Unit:
    """``loss_curves.py`` for one seed (both SRCPs on the same RND pixel batches, 1000 steps),
    then both evaluated zero-shot. Ours alone on the same batches from the same weights:
    with ``precision="bf16"`` (what ``precision="auto"`` picks on a CPU with native bf16),
    or with ``authors_timing`` (the authors' target timing, ``phi_targets_in_loss=True``,
    the control that explains SRCP's state twin gap). An ours-only run also records whether
    it trained on the fp32 twin unit's batches (:func:`same_batches`): the page pairs it
    with that unit only then."""
    def run(work: Path) -> dict[str, Any]:
        import loss_curves

        args = _loss_curve_args(work, seed, precision, authors_timing)
        dataset = _cached("twin_pixels", lambda: loss_curves.load_data(args.data,
                                                                       args.transitions))
        out = Path(args.out)
        tag = loss_curves.ours_only_tag(args) if args.ours_only else None
        if tag is None:
            loss_curves.run_seed(args, dataset, seed, out)
        else:
            loss_curves.run_ours_only(args, dataset, seed, out)
        record = loss_curves.evaluate_seed(args, dataset, seed, out, ours_only=tag)
        if tag is not None:
            record["same_batches"] = same_batches(loss_curves.first_update_losses(
                args, dataset, seed), results.load_units("twin_pixels").get(f"srcp_s{seed}"))
        rows = {side: loss_curves.read_rows(out / f"s{seed}" / f"{side}.csv")
                for side in ((f"ours_{tag}",) if tag else ("ours", "theirs"))}
        record["losses_at"] = {side: {str(s): loss_curves._pick(r, s)
                                      for s in loss_curves.checkpoints_of(args.steps)}
                               for side, r in rows.items()}
        record["train_seconds"] = {side: float(sum(row["seconds"] for row in r))
                                   for side, r in rows.items()}
        return {**record, "method": "srcp", "seed": seed, "steps": args.steps,
                "batch_size": args.batch_size, "width": args.width,
                "transitions": args.transitions,
                "settings": {"data": f"walker rnd, {args.transitions} transitions",
                             "obs_type": "pixels", "look": "fast"}}

    variant = "_".join(v for v in ("" if precision == "fp32" else precision,
                                   "timing" if authors_timing else "") if v)
    name = f"srcp_{variant}_s{seed}" if variant else f"srcp_s{seed}"
    kind = f"twin_pixels/{variant or precision}"
    return Unit("twin_pixels", name, kind, 5400 if not variant else 2400, run,
                needs="native_bf16" if precision == "bf16" else None)


# --- (c) where pixels start to learn ---------------------------------------------------------

CURVE_METHODS = ("srcp", "hilp", "fb")
CURVE_BUDGETS = (2000, 4000, 6000, 8000, 10000)
CURVE_HOURS = 2.0  # about this much training per method on one core; the budgets stop there
#: Per task, at every budget: as many as the random level's, so that both sides of the
#: difference are measured alike (the first units, at 5, are evaluated again from the models
#: kept at their budgets; see :func:`pixel_curve`).
CURVE_EPISODES = 10
RANDOM_EPISODES = 10


def _rnd_pixels(work: Path) -> Any:
    """The RND walker data of ``zero_shot_pixels.py`` (100k transitions, fast look)."""
    import zero_shot_pixels

    root = work / "pixel_curves"
    _cached("rnd_pixels", lambda: zero_shot_pixels.prepare_data("rnd", 100_000, str(root),
                                                                "fast"))
    return root / "data" / "walker" / "rnd"


def curve_methods() -> tuple[str, ...]:
    """The curves' arms: SRCP, HILP and FB, and a fourth, the stability variant that the
    confirmation supports (:func:`stability.confirmation_verdict`), once it does."""
    import stability

    verdict = stability.confirmation_verdict()
    return CURVE_METHODS + ((verdict["supported"],) if verdict and verdict["supported"] else ())


def _curve_config(data: Path, method: str, seed: int, steps: int) -> Any:
    """``method``: a preset, or a stability variant (SRCP with its one setting)."""
    import stability
    import zero_shot_pixels
    from zero_shot_small import RECORDED_SETTINGS

    from srcp_sb3.runs import RunConfig

    variant = method if method in stability.VARIANTS else None
    # zero_shot_pixels.py's sizes; checkpoints every 500 steps (< 10 min on one core).
    return RunConfig(domain="walker", dataset=str(data), method="srcp" if variant else method,
                     steps=steps, seed=seed, obs_type="pixels", batch_size=64,
                     checkpoint_every=500, render_quality="fast", precision="auto",
                     device="cpu", policy_kwargs=zero_shot_pixels.head_sizes(256),
                     hyperparameters={**RECORDED_SETTINGS, **stability.VARIANTS.get(variant, {})})


def pixel_random(work: Path) -> dict[str, Any]:
    """The random-action level with the curves' evaluation, 10 episodes per task."""
    from zero_shot_small import RandomActions

    import srcp_gym
    from srcp_sb3.evaluation import evaluate_zero_shot
    from srcp_sb3.runs import _EnvFactory, load_run_dataset

    cfg = _curve_config(_rnd_pixels(work), "srcp", 0, 0)
    dataset = load_run_dataset(cfg)
    result = evaluate_zero_shot(RandomActions(dataset.action_dim, 0), dataset,
                                _EnvFactory(cfg, None), list(srcp_gym.DOMAINS["walker"].tasks),
                                seed=0, n_episodes=RANDOM_EPISODES, n_inference=10,
                                progress_bar=False)
    return {"method": "random", "returns": {t: float(np.mean(v))
                                            for t, v in result.returns.items()},
            "episodes": result.returns, "eval_episodes": RANDOM_EPISODES}


def pixel_step_time(work: Path) -> dict[str, Any]:
    """ms per update at the curves' sizes, one thread, ``precision="auto"``: the plan."""
    import torch

    from srcp_sb3.methods import method_kwargs
    from srcp_sb3.runs import algorithm_class, load_run_dataset

    data = _rnd_pixels(work)
    out: dict[str, Any] = {"threads": torch.get_num_threads(), "ms_per_step": {}}
    for method in CURVE_METHODS:
        cfg = _curve_config(data, method, 0, 0)
        dataset = load_run_dataset(cfg)
        algo, policy = algorithm_class("pixels")
        model = algo(policy, None, dataset=dataset, batch_size=cfg.batch_size, seed=0,
                     policy_kwargs=cfg.policy_kwargs, device="cpu", precision="auto",
                     **method_kwargs(method))
        rng = np.random.default_rng(0)
        times = []
        for i in range(13):
            batch = model._batch_to_tensors(dataset.sample(cfg.batch_size, rng))
            t = time.perf_counter()
            model.train_step(batch)
            if i >= 3:  # warm-up steps excluded
                times.append(time.perf_counter() - t)
        out["ms_per_step"][method] = 1000 * float(np.median(times))
        out["precision"] = model.precision
    out["hours_for_10k"] = {m: v * 10_000 / 3.6e6 for m, v in out["ms_per_step"].items()}
    return out


def curve_current(record: dict[str, Any]) -> bool:
    """A curve or table record meets the protocol: :data:`CURVE_EPISODES` per task."""
    return record.get("eval_episodes", 0) >= CURVE_EPISODES


def pixel_curve(method: str, seed: int, budget: int, needs: str | None) -> Unit:
    """Pretrain ``method`` on RND walker pixels to ``budget`` steps (continuing the same run
    folder from the previous budget), then evaluate it zero-shot, clean. Where the model at
    ``budget`` is already kept (a record of fewer episodes, or a unit cut off while it
    evaluated), it is evaluated without training again."""
    def run(work: Path) -> dict[str, Any]:
        from srcp_sb3.evaluation import ZeroShotResult
        from srcp_sb3.runs import evaluate_run, pretrain

        folder = work / "pixel_curves" / "runs" / f"{method}_s{seed}"
        kept = budget_model(folder, budget)
        trained = (record or {}).get("train_seconds_this_unit", 0.0)  # made the kept model
        again = kept.exists()
        if not again:
            cfg = _curve_config(_rnd_pixels(work), method, seed, budget)
            t = time.perf_counter()
            pretrain(cfg, folder, resume=(folder / "config.json").exists(),
                     progress_bar=False, verbose=0)
            trained = time.perf_counter() - t
            keep_budget_model(folder, budget)
        result = ZeroShotResult.load(evaluate_run(
            folder, n_episodes=CURVE_EPISODES, progress_bar=False, n_rounds=1,
            checkpoint=str(kept)))
        return {"method": method, "seed": seed, "steps": budget,
                "returns": {t: result.mean(t) for t in result.returns},
                "episodes": result.returns, "eval_episodes": CURVE_EPISODES,
                "inference_transitions": result.n_inference, "train_seconds_this_unit": trained,
                "evaluated_again": again, "settings": _curve_settings(folder)}

    name = f"{method}_s{seed}_{budget}"
    landed = results.load_units("pixel_curves")
    record = landed.get(name)
    if record is not None and (not curve_current(record) or record.get("evaluated_again")):
        # evaluation only: its time is not the time of a unit that trains
        return Unit("pixel_curves", name, "pixel_curves/evaluated_again", 300, run,
                    needs=needs, current=curve_current)
    # A unit that trains: its method's measured training per 2,000 steps (re-evaluated
    # records keep it) and an evaluation; a fixed guess before any has landed.
    trains = [u["train_seconds_this_unit"] for k, u in landed.items()
              if k.startswith(f"{method}_s{seed}_") and "train_seconds_this_unit" in u]
    estimate = float(np.median(trains)) + 400 if trains else {"hilp": 3000}.get(method, 2400)
    return Unit("pixel_curves", name, f"pixel_curves/{method}", estimate, run, needs=needs,
                current=curve_current)


def curve_needs() -> str | None:
    """What a curve or table unit needs of the CPU: native bf16 once the step time (the plan)
    was measured in bf16, so that every budget of a curve trains in the one precision its
    plan timed (a bf16 run resumed where bf16 is not native is ~13× slower)."""
    step = results.load_units("pixel_curves").get("step_time", {})
    return "native_bf16" if step.get("precision") == "bf16" else None


def budget_model(folder: Path, budget: int) -> Path:
    """Where a curve run keeps its model at ``budget`` (its checkpoints keep only the last
    two, and the run goes on past it)."""
    return folder / "budgets" / f"step_{budget}.zip"


def keep_budget_model(folder: Path, budget: int) -> Path:
    """Copy the run's model at ``budget`` aside, atomically: (d) evaluates it under
    color_hard once the curves have chosen their budget."""
    import shutil

    from srcp_gym.atomic import atomic_path

    target = budget_model(folder, budget)
    with atomic_path(target) as tmp:
        shutil.copyfile(folder / "model.zip", tmp)
    return target


def planned_budgets(ms_per_step: float | None) -> tuple[int, ...]:
    """The curve's budgets that about :data:`CURVE_HOURS` of training on one core reaches
    (25% slack; always the first); every budget until the step time is measured."""
    if ms_per_step is None:
        return CURVE_BUDGETS
    reach = 1.25 * CURVE_HOURS * 3.6e6 / ms_per_step
    return tuple(b for i, b in enumerate(CURVE_BUDGETS) if i == 0 or b <= reach)


def curve_plan(methods: tuple[str, ...] = CURVE_METHODS) -> dict[str, tuple[int, ...]]:
    """Per method, its planned budgets (from the ``pixel_curves/step_time`` unit, if any; a
    stability variant's step is SRCP's)."""
    import stability

    ms = results.load_units("pixel_curves").get("step_time", {}).get("ms_per_step", {})
    return {m: planned_budgets(ms.get("srcp" if m in stability.VARIANTS else m))
            for m in methods}


# --- (d) the table at the budget where a method leaves the random level -------------------

TABLE_SEEDS = (0, 1, 2)  # seed 0 is the curve's own run
TABLE_EVALUATIONS = ("clean", "color_hard")
#: "Clearly above random": the difference's interval above 0 and the difference at least
#: this share of the random level (a significant gain of a point or two is not learning).
CLEAR_GAIN = 0.10


def curves_complete() -> bool:
    """Whether (c) has finished: the step time, the random level and every planned budget."""
    units = results.load_units("pixel_curves")
    return {"step_time", "random"} <= set(units) and all(
        curve_current(units.get(f"{m}_s0_{b}", {}))
        for m, budgets in curve_plan().items() for b in budgets)


def above_random(episodes: dict[str, list[float]], random: dict[str, list[float]],
                 reps: int = 10_000, seed: int = 0) -> tuple[float, float, float]:
    """A method's 4-task average minus the random level's, with its 95% interval from a
    bootstrap stratified by task (each task's episodes resampled, on both sides)."""
    rng = np.random.default_rng(seed)
    tasks = sorted(random)
    boot = np.zeros(reps)
    for t in tasks:
        a, b = np.asarray(episodes[t], float), np.asarray(random[t], float)
        boot += rng.choice(a, (reps, a.size)).mean(1) - rng.choice(b, (reps, b.size)).mean(1)
    boot /= len(tasks)
    diff = float(np.mean([np.mean(episodes[t]) - np.mean(random[t]) for t in tasks]))
    lo, hi = np.percentile(boot, [2.5, 97.5])
    return diff, float(lo), float(hi)


def clearly_above(episodes: dict[str, list[float]], random: dict[str, list[float]],
                  below: bool = False) -> bool:
    """Whether a method is clearly above the random level: :func:`above_random`'s interval
    above 0, and a gain of at least :data:`CLEAR_GAIN` of the random level (``below``: the
    same rule the other way)."""
    d, lo, hi = above_random(episodes, random)
    level = float(np.mean([np.mean(v) for v in random.values()]))
    if below:
        return hi < 0 and -d >= CLEAR_GAIN * abs(level)
    return lo > 0 and d >= CLEAR_GAIN * abs(level)


def table_budget() -> int | None:
    """(d)'s budget: the smallest curve budget at which some method is
    :func:`clearly_above` random, decided once every planned unit up to it has landed with
    the protocol's episodes (later budgets cannot change it). None until then, and when no
    budget is (then, with (c) complete, (d) is skipped: that is the finding)."""
    units = results.load_units("pixel_curves")
    if "random" not in units:
        return None
    random = units["random"]["episodes"]
    plan = curve_plan()
    for budget in CURVE_BUDGETS:
        landed = [units.get(f"{m}_s0_{budget}", {}) for m, b in plan.items() if budget in b]
        if not all(curve_current(u) for u in landed):
            return None
        if any(clearly_above(u["episodes"], random) for u in landed):
            return budget
    return None


def pixel_table(method: str, seed: int, budget: int, needs: str | None) -> Unit:
    """(d): ``method`` at ``budget`` on the curves' data, sizes and evaluation, clean and
    under color_hard. Seed 0 is the curve's run, its model kept at that budget: evaluated
    only; seeds 1 and 2 train their own runs, and so does seed 0 where the curve's model is
    not on this machine (the curve ran on another; the record says which)."""
    def run(work: Path) -> dict[str, Any]:
        from srcp_sb3.evaluation import ZeroShotResult
        from srcp_sb3.runs import evaluate_run, pretrain

        trained = 0.0
        folder = work / "pixel_curves" / "runs" / f"{method}_s0"
        checkpoint: Path | None = budget_model(folder, budget)
        if seed != 0 or not checkpoint.exists():
            folder = work / "pixel_table" / "runs" / f"{method}_s{seed}"
            checkpoint = None
            t = time.perf_counter()
            pretrain(_curve_config(_rnd_pixels(work), method, seed, budget), folder,
                     resume=(folder / "config.json").exists(), progress_bar=False, verbose=0)
            trained = time.perf_counter() - t
        evals = {}
        for name in TABLE_EVALUATIONS:
            evals[name] = ZeroShotResult.load(evaluate_run(
                folder, n_episodes=CURVE_EPISODES, progress_bar=False, n_rounds=1,
                checkpoint=str(checkpoint) if checkpoint else None,
                distraction=None if name == "clean" else name))
        return {"method": method, "seed": seed, "steps": budget,
                "returns": {k: {t: r.mean(t) for t in r.returns} for k, r in evals.items()},
                "episodes": {k: r.returns for k, r in evals.items()},
                "eval_episodes": CURVE_EPISODES, "train_seconds_this_unit": trained,
                "from_curve_run": checkpoint is not None,
                "settings": _curve_settings(folder)}

    ms = results.load_units("pixel_curves").get("step_time", {}).get("ms_per_step", {})
    estimate = 1200 + (0 if seed == 0 else budget * ms.get(method, 1500.0) / 1000)
    kind = "pixel_table/curve_model" if seed == 0 else f"pixel_table/{method}"
    return Unit("pixel_table", f"{method}_s{seed}_{budget}", kind, estimate, run, needs=needs,
                current=curve_current)


def table_units(seeds: tuple[int, ...] = TABLE_SEEDS) -> list[Unit]:
    """(d)'s units for ``seeds``, seed by seed, once (c) has chosen a budget; none before,
    or without one."""
    budget = table_budget()
    if budget is None:
        return []
    needs = curve_needs()
    return [pixel_table(m, s, budget, needs) for s in seeds for m in CURVE_METHODS]


def _curve_settings(folder: Path) -> dict[str, Any]:
    """What a curve or table unit records of its run's settings, from the run's config
    (whose precision is what ``auto`` resolved to when the run started)."""
    from srcp_sb3.runs import RunConfig

    cfg = RunConfig.load(folder)
    return {"data": "walker rnd, 100000 transitions", "obs_type": "pixels", "look": "fast",
            "batch_size": cfg.batch_size, "width": 256, "precision": cfg.precision,
            **cfg.hyperparameters}


#: Every preset of the paper's tables beside SRCP, HILP and FB (those are the stability
#: confirmation's runs): zero_shot_small.py's protocol, 3 seeds, 3000 steps.
TABLE_PRESETS = ("sf_lap", "sf_cl", "sf_ae", "sf_lra_sr", "sf_fdm", "hilp_taco", "hilp_ptaco",
                 "srcp_diffusion1")
PRESET_SEEDS, PRESET_STEPS = (0, 1, 2), 3000


def _protocol_run(method: str, seed: int, steps: int, folder: str,
                  precision: str = "fp32") -> Callable[[Path], dict[str, Any]]:
    """One method and seed with zero_shot_small.py's protocol on the stability study's data,
    its run folder under ``work / folder``."""
    def run(work: Path) -> dict[str, Any]:
        import stability
        from zero_shot_small import run_config, train_and_evaluate

        from srcp_sb3.evaluation import ZeroShotResult

        args = stability.protocol_args(method, steps)
        args.precision = precision
        data = str(stability.states_data(work))
        seconds, path = train_and_evaluate(args, data, method, seed, str(work / folder))
        result = ZeroShotResult.load(path)
        return {"method": method, "seed": seed, "steps": steps, "precision": precision,
                "hyperparameters": run_config(args, data, method, seed).hyperparameters,
                "returns": {t: result.mean(t) for t in result.returns},
                "episodes": result.returns, "train_seconds": seconds}

    return run


def preset_unit(method: str, seed: int) -> Unit:
    """One preset and seed with zero_shot_small.py's protocol (the stability study's data)."""
    return Unit("methods", f"{method}_s{seed}", f"methods/{method}",
                1500 if method.startswith("srcp") else 400,
                _protocol_run(method, seed, PRESET_STEPS, "methods"))


#: The bf16 quality gate: SRCP, HILP and FB with the confirmation's protocol, seeds and
#: budget, in fp32 and in bf16 within one unit (where bf16 is native).
GATE_METHODS, GATE_STEPS, GATE_PRECISIONS = ("srcp", "hilp", "fb"), 3000, ("fp32", "bf16")


def bf16_gate_unit(method: str, seed: int) -> Unit:
    """One method and seed trained in fp32, then in bf16: the same machine, data, seed and
    initial weights, so that the pair differs by the precision alone (an fp32 run from
    another CPU family would differ by its kernels and, possibly, its collected data)."""
    def run(work: Path) -> dict[str, Any]:
        runs = {p: _protocol_run(method, seed, GATE_STEPS, f"bf16_gate/{p}", p)(work)
                for p in GATE_PRECISIONS}
        return {"method": method, "seed": seed, "steps": GATE_STEPS,
                "hyperparameters": runs["fp32"]["hyperparameters"],
                "precisions": {p: {k: r[k] for k in ("returns", "episodes", "train_seconds")}
                               for p, r in runs.items()}}

    return Unit("bf16_gate", f"{method}_s{seed}", f"bf16_gate/{method}",
                {"srcp": 1500, "hilp": 450, "fb": 350}[method], run, needs="native_bf16")


def _extra_seed_units(method: str) -> list[Unit]:
    return [u for s in EXTRA_SEEDS[method] for u in (twin_states(method, s),
                                                     twin_control(method, s))]


def all_units() -> list[Unit]:
    """The queue, in order: this CPU family's equivalence checks (3 updates of every case,
    with its own kernels and with portable ones; 1000 on states at the twins' sizes), its
    env throughput, its update time beside the authors' (fp32; bf16 where native), the
    memory soak, the roofline, the state path and `torch.compile`; the model files' size;
    the state twins seed by seed (so a partial campaign has every method), their
    cross-evaluations, FB's extra seeds, the control cells (another stream; the authors'
    target timing); the pixel twins (in bf16 too where native); the pixel learning curves
    (budget by budget) and the table at the budget where a method leaves random, once the
    curves have found one; the bf16 quality gate on states; the stability screen and
    diagnosis (states, then pixels); the pixel twins with the authors' target timing; HILP's
    extra seeds (its five-seed gap, chance at ten); the stability confirmation; SRCP's extra
    seeds (the target timing explains its gap), HILP's and SRCP's extra seeds with the
    authors' timing too (the default now; HILP's after the table); every other preset of
    the paper's tables on states;
    the exploration agents' coverage and the downstream runs on their data last."""
    import exploration
    import stability

    plan, needs = curve_plan(curve_methods()), curve_needs()
    stable = stability.units(Unit)
    confirms = [u for u in stable if u.name.startswith("confirm_")]
    return [equivalence_unit(), portable_equivalence_unit(), equivalence_long_unit(),
            env_throughput_unit(), speed_unit(), speed_unit("bf16"),
            soak_unit(), roofline_unit(), state_path_unit(), compile_unit(), model_size_unit(),
            *(twin_states(m, s) for s in TWIN_SEEDS for m in results.TWIN_METHODS),
            *(twin_cross(m, s) for s in TWIN_SEEDS for m in results.TWIN_METHODS),
            *_extra_seed_units("fb"),  # the gap the controls left unexplained first
            *(twin_control(m, s) for s in TWIN_SEEDS for m in results.TWIN_METHODS),
            *(twin_timing(m, s) for s in TWIN_SEEDS for m in TIMED_METHODS),
            *(twin_pixels(s) for s in PIXEL_TWIN_SEEDS),
            *(twin_pixels(s, "bf16") for s in PIXEL_TWIN_SEEDS),
            Unit("pixel_curves", "step_time", "pixel_curves/step_time", 900, pixel_step_time),
            Unit("pixel_curves", "random", "pixel_curves/random", 900, pixel_random),
            # (d)'s seed 0 evaluates the curves' kept models: first, while they are on this
            # machine; the curves' later budgets, then (d)'s other seeds.
            *table_units((0,)),
            *(pixel_curve(m, 0, b, needs) for b in CURVE_BUDGETS for m in plan
              if b in plan[m]),
            *table_units(TABLE_SEEDS[1:]),
            # The authors' timing is the default since 2026-12-22: HILP's at ten seeds (its
            # extra twin cells have landed; 4 min each), SRCP's with its extra seeds below.
            *(twin_timing("hilp", s) for s in EXTRA_SEEDS["hilp"]),
            *(bf16_gate_unit(m, s) for s in stability.CONFIRM_SEEDS for m in GATE_METHODS),
            *(u for u in stable if u.name.startswith("screen_")),
            *(u for u in stable if u not in confirms and not u.name.startswith("screen_")),
            *(twin_pixels(s, authors_timing=True) for s in PIXEL_TWIN_SEEDS),
            *_extra_seed_units("hilp"),
            *(twin_weights(m, s) for m in results.TWIN_METHODS
              for s in (*TWIN_SEEDS, *EXTRA_SEEDS.get(m, ()))),
            *confirms,
            *_extra_seed_units("srcp"),
            *(twin_timing("srcp", s) for s in EXTRA_SEEDS["srcp"]),
            *(preset_unit(m, s) for s in PRESET_SEEDS for m in TABLE_PRESETS),
            *exploration.units(Unit)]


# --- the queue ----------------------------------------------------------------------------

def _timing_file(work: Path, unit: Unit) -> Path:
    return work / "timing" / f"{unit.benchmark}__{unit.name}.json"


def measured_seconds(work: Path, unit: Unit) -> float:
    """Wall seconds spent on ``unit`` so far, over every attempt."""
    path = _timing_file(work, unit)
    return json.loads(path.read_text())["seconds"] if path.exists() else 0.0


def eta_seconds(work: Path, units: list[Unit]) -> list[float]:
    """Each pending unit's expected remaining time: the median measured time of the finished
    units of its kind (one slow outlier, a unit run beside heavy work, does not set it), else
    its estimate; less what it has already run."""
    finished: dict[str, list[float]] = {}
    for u in all_units():
        if u.done:
            t = results.load_units(u.benchmark)[u.name].get("unit_seconds")
            if t:
                finished.setdefault(u.kind, []).append(t)
    out = []
    for u in units:
        times = finished.get(u.kind)
        full = float(np.median(times)) if times else u.estimate_s
        out.append(max(full - measured_seconds(work, u), 0.1 * full))
    return out


def can_run(unit: Unit) -> str | None:
    """Why this machine cannot run ``unit`` now (None: it can)."""
    if unit.waits is not None and (why := unit.waits()):
        return why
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


BRIEF_NEXT = 5  # units a brief queue lists by name


def print_queue(work: Path, units: list[Unit], brief: bool = False) -> None:
    """Every pending unit with its ETA (or why it cannot run here) and the total; ``brief``
    (between units, in the log): the next few that can run and the count per benchmark."""
    etas = eta_seconds(work, units)
    total, shown, counts = 0.0, 0, {}
    for u, eta in zip(units, etas, strict=True):
        why = can_run(u)
        if why is None:
            total += eta
            counts[u.benchmark] = counts.get(u.benchmark, 0) + 1
        if brief and (why is not None or shown >= BRIEF_NEXT):
            continue
        shown += why is None
        ran = measured_seconds(work, u)
        note = f" (ran {ran / 60:.0f} min so far)" if ran >= 60 else ""
        print(f"  {u.key:<32} {'skip: ' + why if why else f'~{eta / 60:.0f} min'}{note}")
    if brief:
        print("  runnable here, by benchmark: "
              + ", ".join(f"{b} {n}" for b, n in counts.items()))
    print(f"{len(units)} pending, ETA {total / 3600:.1f} h on this machine", flush=True)


class RunningClock:
    """Seconds a unit has run: wall time read every ``period`` seconds, each interval counted
    up to twice the period, so a stopped process (``kill -STOP`` to free its core, a
    suspended machine) does not count its pause into the unit's time and the ETA."""

    def __init__(self, seconds: float = 0.0, period: float = 10.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.seconds, self.period, self.clock = seconds, period, clock
        self.last = clock()

    def tick(self) -> float:
        now = self.clock()
        self.seconds += min(now - self.last, 2 * self.period)
        self.last = now
        return self.seconds


def run_unit(work: Path, unit: Unit, commit: bool) -> Path:
    """Run one unit to its file; its running time is recorded every minute, so a unit that
    is cut off keeps what it measured for the ETA."""
    from srcp_gym.atomic import write_json_atomic

    timing = _timing_file(work, unit)
    timing.parent.mkdir(parents=True, exist_ok=True)
    clock = RunningClock(measured_seconds(work, unit))
    stop = threading.Event()

    def tick() -> None:
        n = 0
        while not stop.wait(clock.period):
            n += 1
            seconds = clock.tick()
            if n % 6 == 0:
                write_json_atomic(timing, {"seconds": seconds})

    thread = threading.Thread(target=tick, daemon=True)
    thread.start()
    try:
        record = unit.run(work)
    finally:
        stop.set()
        thread.join()
        write_json_atomic(timing, {"seconds": clock.tick()})
    record["unit_seconds"] = clock.seconds
    path = results.write_unit(unit.benchmark, unit.name, record)
    timing.unlink()  # in the record now; a later run of the unit (a new protocol) starts at 0
    print(f"done: {unit.key} in {record['unit_seconds'] / 60:.1f} min -> "
          f"{results.shown(path)}", flush=True)
    if commit:
        results.commit_unit(path)
    return path


#: The code a running campaign runs units with: when any of it changes, the campaign
#: restarts itself between two units, so a fix reaches the next unit.
CODE = (HERE, HERE.parent / "srcp_sb3", HERE.parent / "srcp_gym")


def code_fingerprint() -> tuple[tuple[str, float], ...]:
    return tuple(sorted((str(f), f.stat().st_mtime) for root in CODE
                        for f in root.rglob("*.py")))


def restart_if_code_changed(started_with: tuple[tuple[str, float], ...]) -> None:
    """Re-exec this campaign (same arguments) when its code changed since it started, once
    the new code at least lists the queue; a change that does not is reported and the old
    code goes on."""
    if code_fingerprint() == started_with:
        return
    import subprocess

    check = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--list"],
                           capture_output=True, text=True, check=False)
    if check.returncode != 0:
        print("the campaign's code changed but does not list the queue; going on with the "
              f"code it started with:\n{check.stderr[-2000:]}", flush=True)
        return
    print("the campaign's code changed: restarting with it", flush=True)
    sys.stdout.flush()
    os.execv(sys.executable, [sys.executable, str(Path(__file__).resolve()), *sys.argv[1:]])


def pin(cpus: int) -> str:
    """Keep the campaign (and its child processes) on the last ``cpus`` cores."""
    import torch

    torch.set_num_threads(1)
    if hasattr(os, "sched_setaffinity") and cpus < (os.cpu_count() or 1):
        cores = sorted(os.sched_getaffinity(0))[-cpus:]
        os.sched_setaffinity(0, cores)
        return f"cores {cores}"
    return "all cores"


def parse_deadline(text: str, now: float | None = None) -> float:
    """``HH:MM`` (this machine's clock; the next such time) or an ISO date-time, as epoch
    seconds: when the machine, and everything running on it, will stop."""
    import datetime as dt

    now = time.time() if now is None else now
    try:
        if len(text) <= 5 and ":" in text:
            hour, minute = (int(v) for v in text.split(":"))
            today = dt.datetime.fromtimestamp(now).replace(hour=hour, minute=minute,
                                                            second=0, microsecond=0)
            when = today if today.timestamp() > now else today + dt.timedelta(days=1)
            return when.timestamp()
        return dt.datetime.fromisoformat(text).timestamp()
    except ValueError:
        raise SystemExit(f"--deadline {text!r}: give HH:MM (for example 20:50) or an ISO "
                         "date-time (2026-12-21T20:50)") from None


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--list", action="store_true", help="print the pending units and stop")
    p.add_argument("--only", nargs="+", metavar="PATTERN",
                   help="units to run, as benchmark/unit glob patterns (twin_states/*_s1)")
    p.add_argument("--cpus", type=int, default=1, help="cores the campaign may use")
    p.add_argument("--commit", action="store_true", help="git commit each result file")
    p.add_argument("--work", type=Path, default=WORK,
                   help="data and checkpoints, outside the work tree")
    p.add_argument("--deadline", metavar="HH:MM",
                   help="when this machine stops (its work folder may not outlive it): start "
                        "no unit whose ETA runs past it, so the time goes to one that "
                        "finishes")
    args = p.parse_args(argv)
    deadline = parse_deadline(args.deadline) if args.deadline else None
    units = pending(args.only)
    print_queue(args.work, units)
    if args.list:
        return
    if args.commit and (lock := results.stale_git_lock()):
        print(f"warning: {lock} is left from a git that did not finish: with it, no unit can "
              "be committed; remove it if no git command is running", flush=True)
    print(f"campaign on {pin(args.cpus)}, work in {args.work}", flush=True)
    failed: list[str] = []
    skipped: set[str] = set()
    started_with = code_fingerprint()
    while True:
        # Read the queue afresh after each unit: units that appear meanwhile (the
        # confirmation once the screen is complete, a result removed to be re-run) join it.
        unit = None
        queue = pending(args.only)
        etas = dict(zip((u.key for u in queue), eta_seconds(args.work, queue), strict=True)) \
            if deadline is not None else {}
        for u in queue:
            if u.key in failed:
                continue
            why = can_run(u)
            if why is None and deadline is not None and time.time() + etas[u.key] > deadline:
                why = f"~{etas[u.key] / 60:.0f} min would run past --deadline {args.deadline}"
            if why:
                if u.key not in skipped:
                    skipped.add(u.key)
                    print(f"skip: {u.key}: {why}", flush=True)
                continue
            unit = u
            break
        if unit is None:
            break
        print(f"start: {unit.key}", flush=True)
        try:
            run_unit(args.work, unit, args.commit)
        except Exception:  # one unit's bug must not stop the queue; it stays pending
            import traceback

            failed.append(unit.key)
            print(f"FAILED: {unit.key} (stays pending; its work is kept)\n"
                  f"{traceback.format_exc()}", flush=True)
        print_queue(args.work, pending(args.only), brief=True)
        # After a restart a failed unit is tried once more, with the changed code.
        restart_if_code_changed(started_with)
    if failed:
        raise SystemExit(f"{len(failed)} unit(s) failed: {', '.join(failed)}")


if __name__ == "__main__":
    main()
