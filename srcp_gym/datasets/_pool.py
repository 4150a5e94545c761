"""Run independent jobs in spawned worker processes (or in-process with ``workers=0``)."""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable, Collection, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any


def default_workers() -> int:
    """One worker per available core (rendering and physics use about one core each)."""
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        n = os.cpu_count() or 1
    return max(1, n)


def resolve_workers(workers: int | None, work: int, small: int) -> int:
    """``workers`` as given; when None, one per core, or 0 (in-process) for work below
    ``small`` units, where starting processes (a few seconds each) would cost more."""
    if workers is not None:
        return int(workers)
    return 0 if work < small else default_workers()


def die_with_parent(parent_pid: int) -> None:
    """Ask Linux to SIGTERM this process when its parent dies (a SIGKILLed ``srcp render``
    must not leave workers rendering for minutes); elsewhere a no-op."""
    import ctypes
    import signal
    import sys

    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGTERM), 0, 0, 0)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):  # pragma: no cover
            pass
    if os.getppid() != parent_pid:  # the parent died before the request took effect
        os._exit(1)


def _init_worker(parent_pid: int, initializer: Callable[..., None] | None, *initargs) -> None:
    die_with_parent(parent_pid)
    if initializer is not None:
        initializer(*initargs)


class WorkerDied(RuntimeError):
    """A worker process ended abnormally (killed, out of memory, or it could not start)."""


def _main_script() -> str | None:
    """The file a spawned worker re-runs before its first job (None: it re-runs nothing, as
    under ``python -c`` or in a notebook)."""
    import sys

    main = sys.modules.get("__main__")
    if main is None or getattr(main, "__spec__", None) is not None:  # python -m: importable
        return None
    return getattr(main, "__file__", None)


def _check_spawnable() -> None:
    script = _main_script()
    if script is not None and not os.path.isfile(script):
        raise ValueError(
            f"Worker processes cannot start from a script read from {script}: they re-run "
            "the main script, so save it to a file (its work under `if __name__ == "
            "\"__main__\":`) or pass workers=0 (--workers 0).")


def _died_message() -> str:
    script = _main_script()
    if script is not None:
        try:
            with open(script, encoding="utf-8") as f:
                unguarded = "__main__" not in f.read()
        except OSError:
            unguarded = False
        if unguarded:
            return (f"Worker processes could not start: each re-runs {script}, which has no "
                    "`if __name__ == \"__main__\":` guard; put the script's work under it, or "
                    "pass workers=0 (--workers 0).")
    return ("A worker process died (killed or out of memory). Everything finished before it "
            "is saved: run the same command again to continue.")


def run_jobs(jobs: Collection[Any], fn: Callable[[Any], Any], workers: int,
             on_result: Callable[[Any, Any], None],
             initializer: Callable[..., None] | None = None, initargs: Iterable[Any] = ()
             ) -> None:
    """Run ``fn(job)`` for every job and call ``on_result(job, result)`` in this process.

    Results arrive as jobs finish, so callers can record progress durably one job at a time.
    ``workers=0`` runs everything here (no processes). Worker processes are *spawned*, never
    forked: a forked child would inherit this process's OpenGL context. (So, as always with
    spawned processes, a script that starts workers needs ``if __name__ == "__main__":``.)
    """
    if workers < 0:
        raise ValueError(f"workers must be >= 0, got {workers}.")
    if workers == 0 or not jobs:
        if initializer is not None and jobs:
            initializer(*initargs)
        for job in jobs:
            on_result(job, fn(job))
        return
    _check_spawnable()
    workers = min(workers, len(jobs))
    ctx = mp.get_context("spawn")
    pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker,
                               initargs=(os.getpid(), initializer, *tuple(initargs)))
    pending = iter(jobs)
    running: dict[Any, Any] = {}
    try:
        # Keep a bounded number of jobs in flight so results stream in order of completion.
        for job in pending:
            running[pool.submit(fn, job)] = job
            if len(running) >= 2 * workers:
                break
        while running:
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for fut in done:
                job = running.pop(fut)
                on_result(job, fut.result())
                nxt = next(pending, None)
                if nxt is not None:
                    running[pool.submit(fn, nxt)] = nxt
    except BrokenProcessPool as exc:
        raise WorkerDied(_died_message()) from exc
    finally:
        for fut in running:
            fut.cancel()
        pool.shutdown(wait=True, cancel_futures=True)
