"""Rewards of any task for reward-free data, recomputed from the stored physics states.

The reward of transition ``i`` of an episode is the task reward at ``physics[i]`` (the state
after the action), with the actuator controls set from ``action[i]``, through the same
``Domain.task_rewards`` the environments call (some rewards, e.g. point-mass maze's, depend on
the control). One pass computes every task of the domain; results are cached per dataset.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import atomic_path
from ._pool import resolve_workers, run_jobs
from .errors import DatasetError, DatasetMismatchError
from .exorl import EpisodeFile, read_episode


def action_to_control(action: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Map a [-1, 1] action to actuator units, as the environments do (clipping first)."""
    a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
    return low + (a + 1.0) * 0.5 * (high - low)


def relabel_episode(domain, physics: np.ndarray, action: np.ndarray, source: str = "episode"
                    ) -> dict[str, np.ndarray]:
    """Every task's reward for the ``len(physics) - 1`` transitions of one episode."""
    physics = np.asarray(physics, dtype=np.float64)
    action = np.asarray(action)
    expected = domain.get_state().shape
    if physics.ndim != 2 or physics.shape[1:] != expected:
        raise DatasetMismatchError(
            f"{source}: physics states have shape {physics.shape[1:]} but {domain.name!r} has "
            f"{expected}: the data is not from this domain (or its model differs).")
    if action.shape != (len(physics), domain.action_dim):
        raise DatasetMismatchError(
            f"{source}: actions have shape {action.shape}, expected "
            f"({len(physics)}, {domain.action_dim}) for {domain.name!r}.")
    low, high = domain.action_bounds
    out = {task: np.empty(len(physics) - 1, np.float32) for task in domain.tasks}
    for i in range(1, len(physics)):
        domain.set_state(physics[i])
        domain.physics.set_control(action_to_control(action[i], low, high))
        for task, value in domain.task_rewards().items():
            out[task][i - 1] = value
    return out


_worker: dict[str, Any] = {}


def _init_relabel_worker(domain_name: str) -> None:
    from .. import rendering
    from ..domains import make_domain

    rendering.ensure_gl_backend()
    _worker["domain"] = make_domain(domain_name)


def _relabel_job(path: str) -> dict[str, np.ndarray]:
    episode = read_episode(path, ["physics", "action"])
    if "physics" not in episode:
        raise DatasetError(f"{path} has no 'physics' array, so its rewards cannot be relabelled.")
    return relabel_episode(_worker["domain"], episode["physics"], episode["action"], path)


def relabel_files(files: Sequence[EpisodeFile], domain_name: str, workers: int | None = 0,
                  progress: bool = True) -> dict[str, np.ndarray]:
    """Every task's reward for every transition of ``files`` (concatenated in order)."""
    workers = resolve_workers(workers, sum(f.length for f in files), 50_000)
    jobs = [str(f.path) for f in files]
    results: dict[str, dict[str, np.ndarray]] = {}
    bar = None
    if progress and sum(f.length for f in files) > 20_000:
        from tqdm.auto import tqdm

        bar = tqdm(total=sum(f.length for f in files), unit="step", desc="relabelling")

    def record(job, result):
        results[job] = result
        if bar is not None:
            bar.update(len(next(iter(result.values()))))

    try:
        run_jobs(jobs, _relabel_job, workers, record, _init_relabel_worker, (domain_name,))
    finally:
        if bar is not None:
            bar.close()
        if workers == 0:
            _worker.clear()
    tasks = list(next(iter(results.values())))
    return {t: np.concatenate([results[j][t] for j in jobs]) for t in tasks}


def cache_path(cache_dir: Path, fingerprint: str) -> Path:
    return Path(cache_dir) / f"rewards-{fingerprint[:20]}.npz"


def load_cached_rewards(cache_dir: Path | None, fingerprint: str, n: int
                        ) -> dict[str, np.ndarray] | None:
    if cache_dir is None:
        return None
    path = cache_path(cache_dir, fingerprint)
    try:
        with np.load(path, allow_pickle=False) as npz:
            out = {k: npz[k].astype(np.float32) for k in npz.files}
    except (OSError, ValueError, EOFError):
        return None
    if not out or any(v.shape != (n,) for v in out.values()):
        return None
    return out


def save_cached_rewards(cache_dir: Path | None, fingerprint: str,
                        rewards: dict[str, np.ndarray]) -> None:
    """Write the cache atomically; a read-only dataset directory only costs a warning."""
    if cache_dir is None:
        return
    path = cache_path(cache_dir, fingerprint)
    try:
        with atomic_path(path) as tmp, open(tmp, "wb") as f:
            np.savez(f, **rewards)
    except OSError as exc:
        warnings.warn(f"Could not cache relabelled rewards in {path.parent} ({exc}); they are "
                      "kept in memory only.", stacklevel=3)
