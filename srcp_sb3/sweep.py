"""`srcp sweep`: a grid of runs, each pretrained then evaluated as one Ray task.

The sweep file (TOML or JSON) holds `RunConfig` fields at its top level; a list is a grid
axis, anything else is fixed (for the dict fields ``policy_kwargs`` / ``hyperparameters`` an
axis is a list of tables). ``[eval]`` holds the `srcp eval` settings and ``[sweep]`` the
defaults of the command's own flags::

    method = ["srcp", "hilp"]
    seed = [0, 1, 2, 3]
    domain = "walker"
    dataset = "rnd"
    steps = 500000

    [eval]
    episodes = 10
    inference_transitions = 10000

    [sweep]
    out = "sweeps/walker"
    gpus_per_run = 0.5

Each cell is the run folder ``<out>/<field>=<value>,...`` (the varying fields only). A cell
is done when its ``cell.json`` says so for the same settings; a cell with a ``config.json``
but no such marker (killed, or failed) resumes from its last checkpoint.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import json
import os
import re
import time
import traceback
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from srcp_gym.atomic import write_json_atomic, write_text_atomic

from .config_files import load_config_file
from .runs import RunConfig

MARKER = "cell.json"
ERROR_FILE = "error.txt"
#: Traceback lines kept in ``error.txt`` (the tail is where the cause is).
TRACEBACK_TAIL = 60

#: ``[eval]`` keys (the `srcp eval` flag names) -> `evaluate_run` arguments.
EVAL_KEYS = {
    "tasks": "tasks", "episodes": "n_episodes", "inference_transitions": "n_inference",
    "envs": "n_envs", "seed": "seed", "checkpoint": "checkpoint",
    "max_episode_steps": "max_episode_steps", "protocol": "protocol", "rounds": "n_rounds",
    "deterministic": "deterministic", "goal_source": "goal_source",
    "skill_update": "skill_update", "distraction": "distraction",
    "distraction_videos": "distraction_videos",
}
#: ``[sweep]`` keys: defaults of the `srcp sweep` flags.
SWEEP_KEYS = ("out", "address", "cpus_per_run", "gpus_per_run", "retries")
RUN_FIELDS = tuple(f.name for f in dataclasses.fields(RunConfig) if f.name !=
                   "dataset_fingerprint")  # found by pretrain, not chosen
_UNSAFE = re.compile(r"[^A-Za-z0-9_.+=,-]+")


@dataclass
class SweepSpec:
    """A parsed sweep file: fixed fields, grid axes, eval and sweep settings."""

    fixed: dict[str, Any]
    axes: dict[str, list[Any]]
    eval: dict[str, Any] = field(default_factory=dict)  # evaluate_run keyword arguments
    options: dict[str, Any] = field(default_factory=dict)  # [sweep] table


@dataclass
class Cell:
    """One grid point: its folder name, the varying values and the full run config."""

    name: str
    values: dict[str, Any]
    config: RunConfig


def _norm(key: str) -> str:
    return key.replace("-", "_")


def parse_spec(data: Mapping[str, Any], where: str = "sweep file") -> SweepSpec:
    """Split a sweep table into fixed fields and axes; unknown names are refused."""
    data = {_norm(k): v for k, v in data.items()}
    eval_table = data.pop("eval", {}) or {}
    options = data.pop("sweep", {}) or {}
    for name, table in (("eval", eval_table), ("sweep", options)):
        if not isinstance(table, dict):
            raise ValueError(f"{where}: [{name}] must be a table, got {table!r}.")
    unknown = sorted(set(data) - set(RUN_FIELDS))
    if unknown:
        raise ValueError(f"{where}: unknown run field(s) {unknown}; valid RunConfig fields: "
                         f"{list(RUN_FIELDS)} (and the tables [eval], [sweep]).")
    eval_table = {_norm(k): v for k, v in eval_table.items()}
    unknown = sorted(set(eval_table) - set(EVAL_KEYS))
    if unknown:
        raise ValueError(f"{where}: unknown [eval] key(s) {unknown}; valid: {list(EVAL_KEYS)}.")
    options = {_norm(k): v for k, v in options.items()}
    unknown = sorted(set(options) - set(SWEEP_KEYS))
    if unknown:
        raise ValueError(f"{where}: unknown [sweep] key(s) {unknown}; valid: {list(SWEEP_KEYS)}.")
    fixed, axes = {}, {}
    for key, value in data.items():
        if isinstance(value, list):
            if not value:
                raise ValueError(f"{where}: {key} = [] leaves the grid empty; give it at least "
                                 "one value.")
            axes[key] = value
        else:
            fixed[key] = value
    if isinstance(eval_table.get("tasks"), str):
        eval_table["tasks"] = [eval_table["tasks"]]
    return SweepSpec(fixed, axes, {EVAL_KEYS[k]: v for k, v in eval_table.items()}, options)


def load_spec(path: str | Path) -> SweepSpec:
    """Read a TOML/JSON sweep file (the same reader as `--config`)."""
    return parse_spec(load_config_file(path), where=str(path))


def format_value(value: Any) -> str:
    """A value as part of a folder name: dataset paths by their name, dicts as k-v+k-v."""
    if isinstance(value, dict):
        text = "+".join(f"{k}-{format_value(v)}" for k, v in sorted(value.items())) or "none"
    elif isinstance(value, bool):
        text = str(value).lower()
    elif isinstance(value, (list, tuple)):
        text = "-".join(map(format_value, value))
    elif isinstance(value, str) and ("/" in value or "\\" in value):
        text = Path(value).name
    else:
        text = str(value)
    return _UNSAFE.sub("_", text).strip("._") or "_"


def cell_name(values: Mapping[str, Any]) -> str:
    """``field=value,...`` in the sweep file's axis order; ``base`` for a one-cell grid."""
    if not values:
        return "base"
    return ",".join(f"{k}={format_value(v)}" for k, v in values.items())


def report_labels(states: list[CellState]) -> dict[Path, str]:
    """The report's column of each cell: its method, and the values of the axes other than
    method and seed (``srcp [steps=1000]``), so that cells of other settings are not pooled
    as seeds; empty when only methods and seeds vary."""
    labels = {}
    for s in states:
        other = {k: v for k, v in s.cell.values.items() if k not in ("method", "seed")}
        if other:
            labels[s.folder] = f"{s.cell.config.method} [{cell_name(other)}]"
    return labels


def expand_grid(spec: SweepSpec) -> list[Cell]:
    """Every combination of the axes (the last axis varies fastest), as named cells."""
    keys = list(spec.axes)
    cells = []
    for combo in itertools.product(*(spec.axes[k] for k in keys)):
        values = dict(zip(keys, combo))
        try:
            cfg = RunConfig(**{**spec.fixed, **values})
            cfg.validate(f"cell {cell_name(values)}: ")
        except TypeError as exc:
            raise ValueError(f"cell {cell_name(values)}: {exc}.") from exc
        cells.append(Cell(cell_name(values), values, cfg))
    if not cells:
        raise ValueError("The sweep grid is empty.")
    # Two cells in one folder would share checkpoints: number the clashes (e.g. two dataset
    # paths with the same last component).
    seen: dict[str, int] = {}
    for c in cells:
        seen[c.name] = seen.get(c.name, 0) + 1
    count: dict[str, int] = {}
    for c in cells:
        if seen[c.name] > 1:
            count[c.name] = count.get(c.name, 0) + 1
            c.name = f"{c.name},cell={count[c.name]}"
    return cells


def _marker_key(cfg: RunConfig, eval_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """What a done marker must match: the run's settings and the evaluation's."""
    conf = dataclasses.asdict(cfg)
    conf.pop("dataset_fingerprint", None)
    return json.loads(json.dumps({"config": conf, "eval": dict(eval_kwargs)}, default=str))


def read_marker(folder: Path) -> dict[str, Any] | None:
    try:
        return json.loads((folder / MARKER).read_text())
    except (OSError, ValueError):
        return None


def is_done(folder: Path, cfg: RunConfig, eval_kwargs: Mapping[str, Any]) -> bool:
    """Done for these settings: a changed ``steps`` or ``[eval]`` makes the cell run again."""
    m = read_marker(folder)
    return bool(m and m.get("status") == "done" and m.get("key") == _marker_key(cfg, eval_kwargs)
                and Path(folder, m.get("result", "")).is_file())


def run_cell(folder: str, cfg_dict: dict[str, Any], eval_kwargs: dict[str, Any]) -> dict:
    """Pretrain (resuming when the folder holds a run) and evaluate one cell.

    Runs inside a Ray worker. The done marker is written last and atomically, so a cell
    killed at any point is not taken for done.
    """
    from .runs import evaluate_run, model_steps, pretrain

    run = Path(folder)
    run.mkdir(parents=True, exist_ok=True)
    cfg = RunConfig(**cfg_dict)
    key = _marker_key(cfg, eval_kwargs)
    start = time.time()
    write_json_atomic(run / MARKER, {"status": "running", "started": start, "key": key})
    try:
        if (model_steps(run / "model.zip") or -1) < cfg.steps:  # else: only eval is left
            pretrain(cfg, run, resume=(run / "config.json").exists(), progress_bar=False,
                     verbose=0)
        result = evaluate_run(run, progress_bar=False, **eval_kwargs)
    except BaseException as exc:
        lines = traceback.format_exc().splitlines()[-TRACEBACK_TAIL:]
        write_text_atomic(run / ERROR_FILE, "\n".join(lines) + "\n")
        write_json_atomic(run / MARKER, {"status": "error", "started": start, "key": key,
                                         "error": f"{type(exc).__name__}: {exc}"})
        raise
    (run / ERROR_FILE).unlink(missing_ok=True)  # an earlier attempt's error is stale now
    info = {"status": "done", "started": start, "finished": time.time(), "key": key,
            "result": str(result.relative_to(run))}
    write_json_atomic(run / MARKER, info)
    return info


@dataclass
class CellState:
    cell: Cell
    folder: Path
    status: str = "pending"  # pending / running / done / failed / skipped
    attempts: int = 0
    error: str | None = None
    seconds: float | None = None
    submitted: float = 0.0  # when this attempt was handed to Ray


@dataclass
class SweepResult:
    out: Path
    states: list[CellState]
    report: Path | None

    def count(self, status: str) -> int:
        return sum(s.status == status for s in self.states)


def _ray():
    try:
        import ray
    except ImportError as exc:
        raise ImportError("`srcp sweep` runs on Ray, which is not installed: "
                          "pip install 'srcp[sweep]'") from exc
    return ray


class _Progress:
    """The live table (rich) or plain lines: cells pending/running/done/failed, ETA."""

    max_rows = 25

    def __init__(self, states: list[CellState], live: bool):
        self.states, self.t0 = states, time.time()
        self.live = None
        if live:
            from rich.live import Live

            self.live = Live(self._table(), refresh_per_second=2, transient=False)
            self.live.start()

    def eta(self) -> float | None:
        took = [s.seconds for s in self.states if s.status == "done" and s.seconds]
        left = [s for s in self.states if s.status in ("pending", "running")]
        if not took or not left:
            return None if left else 0.0
        # As many cells at once as are running now: the queue drains in waves of that size.
        width = max(1, sum(s.status == "running" for s in self.states))
        return sum(took) / len(took) * len(left) / width

    def counts(self) -> dict[str, int]:
        keys = ("pending", "running", "done", "failed", "skipped")
        return {k: sum(s.status == k for s in self.states) for k in keys}

    def summary(self) -> str:
        eta = self.eta()
        text = ", ".join(f"{v} {k}" for k, v in self.counts().items())
        return text + ("" if eta is None else f"; ETA {_hms(eta)}")

    def _table(self):
        from rich.table import Table

        t = Table(title=f"srcp sweep — {self.summary()}", show_lines=False)
        for col in ("cell", "status", "attempts", "time"):
            t.add_column(col)
        style = {"done": "green", "failed": "red", "running": "yellow", "skipped": "dim"}
        rows = self.states
        if len(rows) > self.max_rows:  # a paper grid has hundreds: show what needs eyes
            order = {"running": 0, "failed": 1, "pending": 2, "done": 3, "skipped": 4}
            rows = sorted(rows, key=lambda s: order[s.status])[: self.max_rows]
            t.caption = f"{len(self.states) - len(rows)} more cell(s) not shown"
        for s in rows:
            t.add_row(s.cell.name, f"[{style.get(s.status, '')}]{s.status}", str(s.attempts),
                      "" if s.seconds is None else _hms(s.seconds))
        return t

    def update(self, state: CellState | None = None, message: str = "") -> None:
        if self.live is not None:
            self.live.update(self._table())
        elif state is not None:
            print(f"[{_hms(time.time() - self.t0)}] {state.cell.name}: {state.status}"
                  f"{' ' + message if message else ''} ({self.summary()})", flush=True)

    def close(self) -> None:
        if self.live is not None:
            self.live.update(self._table())
            self.live.stop()


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


@contextlib.contextmanager
def sigterm_as_exit() -> Iterator[None]:
    """SIGTERM raises SystemExit here (in the main thread), so the ``finally`` that shuts a
    local Ray down runs: a terminated driver must not leave ``ray::`` workers behind."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum, frame):
        raise SystemExit(128 + signum)

    before = signal.signal(signal.SIGTERM, stop)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, before)


#: A driver that starts a local Ray records its processes here (one file per driver), so that
#: the next sweep of the folder can stop those a SIGKILLed driver left running.
RAY_RECORD = "ray-driver-{pid}.json"


def _stat_fields(pid: int | str) -> list[str] | None:
    """Fields 3.. of ``/proc/<pid>/stat`` (state, ppid, ...); None when gone or without /proc."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return text[text.rindex(")") + 2:].split()  # after "pid (comm) ", comm may hold spaces


def process_start(pid: int) -> int | None:
    """When the live process ``pid`` started (clock ticks after boot): with the pid, it names
    one process, not a later one given the same pid. None when gone or a zombie."""
    fields = _stat_fields(pid)
    if fields is None or fields[0] in ("Z", "X"):
        return None
    return int(fields[19])  # field 22, starttime


def _cmdline(pid: int) -> str:
    try:
        raw = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return ""
    return raw.replace(b"\0", b" ").decode(errors="replace").strip()


def _is_ray(pid: int, start: int | None) -> bool:
    """``pid`` is still the process that started at ``start``, and a Ray one."""
    return start is not None and process_start(pid) == start and "ray" in _cmdline(pid)


def _descendants(pid: int) -> list[int]:
    """Every process below ``pid``: a local Ray's GCS and raylet are the driver's children,
    its workers and agents the raylet's."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").glob("[0-9]*"):
        fields = _stat_fields(entry.name)
        if fields is not None:
            children.setdefault(int(fields[1]), []).append(int(entry.name))
    found, todo = [], [pid]
    while todo:
        kids = children.get(todo.pop(), [])
        found += kids
        todo += kids
    return sorted(found)


class RayRecord:
    """The local Ray processes this driver started, in ``<folder>/ray-driver-<pid>.json``
    (written atomically), until the driver shuts its Ray down and removes the file."""

    def __init__(self, folder: Path, session_dir: str | None = None):
        self.path = folder / RAY_RECORD.format(pid=os.getpid())
        self.session_dir = session_dir
        self.processes: dict[int, int | None] = {}

    def update(self) -> None:
        """Record the Ray processes below the driver now, if they changed (Ray starts
        workers as cells need them)."""
        now = {pid: process_start(pid) for pid in _descendants(os.getpid())
               if "ray" in _cmdline(pid)}
        if now == self.processes:
            return
        self.processes = now
        me = os.getpid()
        write_json_atomic(self.path, {
            "driver": {"pid": me, "start": process_start(me)}, "session_dir": self.session_dir,
            "processes": [{"pid": pid, "start": start, "cmdline": _cmdline(pid)[:200]}
                          for pid, start in now.items()]})

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)


def stop_stale_ray(folder: Path, grace_s: float = 5.0) -> list[int]:
    """Stop what an earlier driver of this sweep recorded (`RayRecord`) if that driver died
    without shutting its Ray down (SIGKILL, the OOM killer); return the pids stopped.

    Only recorded processes that are still the same process (start time) and a Ray one
    (``ray`` in the command line) are signalled: a pid the system gave to another process
    since is left alone. A record whose driver still runs is left alone too.
    """
    stopped = []
    for path in sorted(folder.glob(RAY_RECORD.format(pid="*"))):
        try:
            record = json.loads(path.read_text())
            driver, procs = record["driver"], record["processes"]
            alive = driver["start"] is not None and process_start(driver["pid"]) == driver["start"]
        except (OSError, ValueError, KeyError, TypeError):
            continue  # not a record this code wrote; nothing in it to trust
        if alive:
            continue
        left = {p["pid"]: p["start"] for p in procs if _is_ray(p["pid"], p["start"])}
        _terminate(left, grace_s)
        path.unlink(missing_ok=True)
        if left:
            print(f"Stopped {len(left)} Ray process(es) left running by the killed sweep driver "
                  f"{driver['pid']} (Ray session {record.get('session_dir')}).", flush=True)
        stopped += list(left)
    return stopped


def _terminate(processes: Mapping[int, int | None], grace_s: float) -> None:
    """SIGTERM, then SIGKILL those still there after ``grace_s`` (Ray's agents outlive a
    SIGTERM once their raylet is gone)."""
    import signal

    left = dict(processes)
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in left:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, sig)
        deadline = time.time() + grace_s
        while True:
            left = {pid: start for pid, start in left.items() if _is_ray(pid, start)}
            if not left:
                return
            if time.time() > deadline:
                break
            time.sleep(0.05)


@contextlib.contextmanager
def _driver_ray(ray, address: str | None,
                record_in: Path | None) -> Iterator[RayRecord | None]:
    """Ray for this driver: started here unless it is up already, then shut down however the
    driver ends (SIGTERM and Ctrl-C included). What it starts on this machine is recorded in
    ``record_in`` until then: if this driver is SIGKILLed, the next sweep stops it."""
    if ray.is_initialized():
        yield None
        return
    record = None
    with sigterm_as_exit():
        try:
            context = ray.init(address=address, ignore_reinit_error=True)
            if record_in is not None:
                info = getattr(context, "address_info", None) or {}
                record = RayRecord(record_in, info.get("session_dir"))
                record.update()
            yield record
        finally:
            ray.shutdown()
            if record is not None:
                record.remove()


def run_sweep(spec: SweepSpec, out: str | Path, *, address: str | None = None,
              cpus_per_run: float = 1.0, gpus_per_run: float = 0.0, retries: int = 2,
              progress: bool = True, report: bool = True,
              cell_fn: Callable[..., dict] = run_cell, poll_s: float = 1.0) -> SweepResult:
    """Run every cell not done yet as a Ray task; retry failures; then `srcp report`.

    Ray is started here (this machine's cores, or ``address``/``RAY_ADDRESS``) unless it is
    already; it is shut down again only if started here. Ray processes that a killed earlier
    driver of ``out`` left running are stopped first (`stop_stale_ray`).
    """
    ray = _ray()
    if retries < 0 or cpus_per_run < 0 or gpus_per_run < 0:
        raise ValueError("--retries, --cpus-per-run and --gpus-per-run must not be negative.")
    out = Path(out).resolve()
    cells = expand_grid(spec)
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "sweep.json", {
        "fixed": spec.fixed, "axes": spec.axes, "eval": spec.eval,
        "cells": [c.name for c in cells]})
    for c in cells:
        c.config = RunConfig(**_absolute_paths(dataclasses.asdict(c.config)))
    states = [CellState(c, out / c.name) for c in cells]
    for s in states:
        if is_done(s.folder, s.cell.config, spec.eval):
            s.status = "skipped"
    todo = [s for s in states if s.status == "pending"]
    local = address is None and "RAY_ADDRESS" not in os.environ
    stop_stale_ray(out)
    with contextlib.ExitStack() as stack:
        record = stack.enter_context(_driver_ray(ray, address, out if local else None)) \
            if todo else None
        bar = _Progress(states, live=progress)
        stack.callback(bar.close)
        if todo:
            _check_resources(ray, cpus_per_run, gpus_per_run, local=local)
            # Retries are the driver's: a raised error and a killed worker are handled alike,
            # and each retry resumes from the checkpoint the failed attempt left.
            remote = ray.remote(cell_fn).options(num_cpus=cpus_per_run,
                                                 num_gpus=gpus_per_run, max_retries=0)
            pending: dict[Any, CellState] = {}

            def submit(s: CellState) -> None:
                s.attempts += 1
                s.submitted = time.time()
                cfg = dataclasses.asdict(s.cell.config)
                pending[remote.remote(str(s.folder), cfg, dict(spec.eval))] = s

            for s in todo:
                submit(s)
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1, timeout=poll_s)
                for ref in ready:
                    s = pending.pop(ref)
                    try:
                        info = ray.get(ref)
                        s.status, s.error = "done", None
                        s.seconds = info.get("finished", time.time()) - info.get("started", 0)
                        bar.update(s)
                    except Exception as exc:  # RayTaskError, WorkerCrashedError, ...
                        s.error = _short_error(exc)
                        if s.attempts <= retries:
                            s.status = "pending"
                            bar.update(s, f"attempt {s.attempts} failed ({s.error}); retrying")
                            submit(s)
                        else:
                            s.status = "failed"
                            _record_failure(s, exc)
                            bar.update(s, s.error)
                # Running = the worker has written its "running" marker (one left by a
                # killed earlier sweep is older than this attempt).
                for s in pending.values():
                    if s.status == "pending":
                        m = read_marker(s.folder)
                        if m and m.get("status") == "running" and \
                                m.get("started", 0) >= s.submitted:
                            s.status = "running"
                            bar.update(s)
                if bar.live is not None:
                    bar.update()
                if record is not None:
                    record.update()
    report_path = None
    done = [s for s in states if s.status in ("done", "skipped")]
    finished = [s.folder for s in done]
    target = out / "report" / "report.md"
    if report and finished and (todo or not target.exists()):
        from .report import write_report

        report_path = write_report([str(f) for f in finished], out / "report",
                                   labels=report_labels(done))
    elif target.exists():
        report_path = target
    write_json_atomic(out / "status.json", {
        s.cell.name: {"status": s.status, "attempts": s.attempts, "error": s.error}
        for s in states})
    return SweepResult(out, states, report_path)


def _check_resources(ray, cpus: float, gpus: float, local: bool) -> None:
    """A cell asking for more than the cluster has would wait for ever: say so instead."""
    have = ray.cluster_resources()
    short = [f"{n} {what} per run, the cluster has {have.get(what.upper(), 0):g}"
             for n, what in ((cpus, "cpu"), (gpus, "gpu")) if n > have.get(what.upper(), 0)]
    if not short:
        return
    text = "No cell can start: " + "; ".join(short) + " (--cpus-per-run / --gpus-per-run)."
    if local:
        raise ValueError(text)
    import warnings

    warnings.warn(text + " Waiting in case the cluster autoscales.", stacklevel=3)


def _absolute_paths(cfg: dict[str, Any]) -> dict[str, Any]:
    """Relative paths made absolute: a Ray worker need not share the driver's directory."""
    for key in ("dataset_root", "pixels_dir"):
        if cfg.get(key):
            cfg[key] = str(Path(cfg[key]).resolve())
    if Path(cfg["dataset"]).exists():  # else a dataset name under the root
        cfg["dataset"] = str(Path(cfg["dataset"]).resolve())
    return cfg


def _short_error(exc: BaseException) -> str:
    """The cause of a Ray error in one line (RayTaskError wraps the task's exception)."""
    cause = getattr(exc, "cause", None)
    if isinstance(cause, BaseException):
        return f"{type(cause).__name__}: {cause}".splitlines()[0][:300]
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[-1] if text else ''}"[:300]


def _record_failure(s: CellState, exc: BaseException) -> None:
    """A failed cell keeps its traceback tail (the worker's, or Ray's for a dead worker)."""
    s.folder.mkdir(parents=True, exist_ok=True)
    if not (s.folder / ERROR_FILE).exists() or "Worker" in type(exc).__name__:
        lines = str(exc).splitlines()[-TRACEBACK_TAIL:]
        write_text_atomic(s.folder / ERROR_FILE, "\n".join(lines) + "\n")
    m = read_marker(s.folder) or {}
    m.update(status="failed", attempts=s.attempts, error=s.error)
    write_json_atomic(s.folder / MARKER, m)


def format_summary(result: SweepResult) -> str:
    lines = [f"Sweep {result.out}: {result.count('done')} done, {result.count('skipped')} "
             f"already done, {result.count('failed')} failed of {len(result.states)} cell(s)."]
    for s in result.states:
        if s.status == "failed":
            lines.append(f"  FAILED {s.cell.name} after {s.attempts} attempt(s): {s.error} "
                         f"(traceback: {s.folder / ERROR_FILE})")
    if result.report:
        lines.append(f"Report: {result.report}")
    return "\n".join(lines)


__all__ = ["Cell", "RayRecord", "SweepSpec", "cell_name", "expand_grid", "load_spec",
           "parse_spec", "run_cell", "run_sweep", "stop_stale_ray"]

