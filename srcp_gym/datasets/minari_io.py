"""Minari interop: export an ExORL-format dataset as a Minari dataset, and import one back.

A Minari episode of ``T`` steps holds ``T + 1`` observations (the reset, then one per step)
and ``T`` actions, rewards, terminations and truncations. Our ExORL episode has ``T + 1``
rows whose row 0 is the reset (zero action, reward 0, discount 1), so the mapping is
``observations = observation``, ``actions = action[1:]``, ``rewards = task_reward[1:]``.
``infos`` keep every row (``T + 1``, as Minari's own DataCollector stores reset infos):

* ``physics``: ``physics.get_state()`` per row (what makes relabelling and rendering possible);
* ``task_rewards/<task>``: every task's reward per row (recomputed from physics when an
  episode lacks ``task_reward_<task>``, e.g. ExORL's own files);
* ``discount``: ExORL's discount per row;
* ``state``: the state observation, for pixel exports only (ours always stores it).

The env spec is that of our registered id (``SRCP/WalkerWalkStates-v0``, ...) with its
kwargs, so ``minari.load_dataset(name).recover_environment()`` builds our env with the task.
Minari keeps datasets under ``$MINARI_DATASETS_PATH`` (default ``~/.minari/datasets``).
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import CorruptEpisodeError, DatasetError, DatasetNotFoundError
from .exorl import TASK_REWARD_PREFIX, episode_index_of, read_episode, scan_buffer, write_episode
from .paths import BUFFER_DIR, collection_directory, dataset_name, locate

INSTALL_HINT = "pip install 'srcp[minari]'"
# Minari's own grammar is (namespace/)name(-vN) with the version optional; we require the
# version so that a re-export under a new version never collides with an old one.
_ID_RE = re.compile(r"^(?:[\w:.-]+/)*[\w:.-]+?-v\d+$")
_ID_HELP = ("Minari dataset ids look like 'namespace/name-v0' (letters, digits, '_', '-', "
            "'.' and ':'; an optional namespace ending in '/'; a version '-v<N>' at the end), "
            "e.g. 'srcp/walker-rnd-v0'.")


def _minari():
    """Import Minari lazily: it is an optional extra."""
    try:
        import minari
        from minari.dataset._storages import hdf5_storage  # noqa: F401  (needs h5py)
    except ImportError as exc:
        raise ImportError(f"Minari interop needs the 'minari' package with h5py ({exc}); "
                          f"install it with `{INSTALL_HINT}`.") from exc
    return minari


def check_dataset_id(dataset_id: str) -> str:
    """Return ``dataset_id`` if it follows Minari's naming rules, else raise DatasetError."""
    if not _ID_RE.match(dataset_id):
        raise DatasetError(f"Invalid Minari dataset id {dataset_id!r}. {_ID_HELP}")
    from minari.dataset.minari_dataset import parse_dataset_id

    try:
        parse_dataset_id(dataset_id)
    except ValueError as exc:
        raise DatasetError(f"Invalid Minari dataset id {dataset_id!r}: {exc} {_ID_HELP}") from exc
    return dataset_id


def minari_path(dataset_id: str) -> Path:
    """Where Minari keeps ``dataset_id`` (under ``$MINARI_DATASETS_PATH``)."""
    from minari.storage.datasets_root_dir import get_dataset_path

    return Path(get_dataset_path(dataset_id))


@dataclass
class ExportReport:
    dataset_id: str
    path: Path
    n_episodes: int
    n_steps: int
    env_id: str
    relabelled: int  # episodes whose task rewards were recomputed from physics


@dataclass
class ImportReport:
    dataset_id: str
    buffer: Path
    n_episodes: int
    n_steps: int
    domain: str


# -- export ----------------------------------------------------------------------------------
def _episode_rewards(domain_obj, physics: np.ndarray, action: np.ndarray) -> dict[str, np.ndarray]:
    """Every task's reward at every row (row 0 included), as the env computes it live."""
    from .relabel import relabel_episode

    rest = relabel_episode(domain_obj, physics, action)
    first = relabel_episode(domain_obj, physics[[0, 0]], action[[0, 0]])  # row 0 alone
    return {t: np.concatenate([first[t], rest[t]]).astype(np.float32) for t in rest}


def _read_checked(path: Path, domain: str) -> dict[str, np.ndarray]:
    from .domain_fit import check_episode

    episode = read_episode(path)
    for key in ("observation", "action", "physics"):
        if key not in episode:
            why = (" (without physics the data cannot be relabelled or re-rendered)"
                   if key == "physics" else "")
            raise CorruptEpisodeError(f"{path}: has no {key!r} array{why}.")
    check_episode(path, {k: v.shape for k, v in episode.items()}, domain, True)
    for key in ("observation", "action", "physics"):
        if not np.isfinite(episode[key]).all():
            raise CorruptEpisodeError(f"{path}: {key!r} holds NaN or infinite values.")
    return episode


def export_minari(dataset: str | os.PathLike, domain: str, task: str, dataset_id: str, *,
                  obs_type: str = "states", root: str | os.PathLike | None = None,
                  image_size: int = 64, camera_id: int | str | None = None,
                  render_quality: str = "default", overwrite: bool = False,
                  author: str | None = None, description: str | None = None) -> ExportReport:
    """Write the ExORL dataset ``dataset`` (a name under the root, or a path) as the Minari
    dataset ``dataset_id``, with ``task``'s rewards and our env's spec."""
    import gymnasium as gym

    from .. import rendering
    from ..domains import get_domain_class, make_domain
    from ..registration import env_id, register_envs

    minari = _minari()
    from minari.data_collector import EpisodeBuffer

    cls = get_domain_class(domain)
    if task not in cls.tasks:
        raise DatasetError(f"Unknown task {task!r} for {domain!r}; its tasks are "
                           f"{list(cls.tasks)}.")
    if obs_type not in ("states", "pixels"):
        raise DatasetError(f"--obs-type must be 'states' or 'pixels', got {obs_type!r}.")
    check_dataset_id(dataset_id)
    loc = locate(dataset, domain, root)
    paths = sorted(scan_buffer(loc.buffer), key=episode_index_of)
    if not paths:
        from .dataset import not_found_message

        raise DatasetNotFoundError(not_found_message(loc, domain, os.fspath(dataset)))
    target = minari_path(dataset_id)
    if target.exists() and not overwrite:
        raise DatasetError(f"Minari dataset {dataset_id!r} already exists at {target}; pass "
                           "--overwrite to replace it, or choose another name or version.")

    frames_ds = None
    env_kwargs: dict[str, Any] = {}
    if obs_type == "pixels":
        from .dataset import load_dataset

        # Only the frames `srcp render` made are exported: rendering here would hide an hour
        # of work inside an export, and the store's settings become the env's.
        frames_ds = load_dataset(loc.directory, domain, "pixels", image_size=image_size,
                                 camera_id=camera_id, render_quality=render_quality,
                                 on_corrupt="raise", progress=False)
        settings = frames_ds.render_settings
        paths = [f.path for f in frames_ds.files]
        env_kwargs = {"image_size": settings["image_size"], "camera_id": settings["camera_id"],
                      "render_quality": settings["render_quality"],
                      "frame_stack": frames_ds.frame_stack}

    register_envs()
    eid = env_id(domain, task, obs_type)
    env = gym.make(eid, **env_kwargs)
    rendering.ensure_gl_backend()
    domain_obj = make_domain(domain)

    def episodes() -> Iterator[Any]:
        for k, path in enumerate(paths):
            ep = _read_checked(path, domain)
            n = len(ep["observation"])
            rewards = {t: ep[TASK_REWARD_PREFIX + t].reshape(n).astype(np.float32)
                       for t in cls.tasks if TASK_REWARD_PREFIX + t in ep}
            if len(rewards) < len(cls.tasks):
                rewards = _episode_rewards(domain_obj, ep["physics"], ep["action"])
                counts["relabelled"] += 1
            discount = ep.get("discount", np.ones(n, np.float32)).reshape(n).astype(np.float32)
            terminated = discount[1:] == 0
            truncated = np.zeros(n - 1, bool)
            truncated[-1] = not terminated[-1]
            infos: dict[str, Any] = {"physics": ep["physics"].astype(np.float64),
                                     "task_rewards": rewards, "discount": discount}
            if frames_ds is not None:
                start = int(frames_ds.index.starts[k])
                rows = np.arange(start, start + n)
                obs = frames_ds.observations(rows, np.full(n, start))
                infos["state"] = ep["observation"].astype(np.float32)
            else:
                obs = ep["observation"].astype(np.float32)
            counts["steps"] += n - 1
            yield EpisodeBuffer(id=k, observations=obs,
                                actions=ep["action"][1:].astype(np.float32),
                                rewards=rewards[task][1:].astype(np.float64),
                                terminations=terminated, truncations=truncated, infos=infos)

    counts = {"relabelled": 0, "steps": 0}
    # --overwrite: the old dataset is set aside, not deleted, until the new one is complete.
    backup = target.with_name(f".{target.name}.old-{os.getpid()}")
    if target.exists():
        target.rename(backup)
    try:
        with warnings.catch_warnings():
            # Minari warns about every optional metadata field left empty.
            warnings.filterwarnings("ignore", message=".*is set to None", category=UserWarning)
            it = episodes()
            first = [next(it)]
            # Lossless pixels: Minari would JPEG-encode image observations by default.
            ds = minari.create_dataset_from_buffers(
                dataset_id, first, env=env, algorithm_name=loc.name, author=author,
                description=description or f"srcp {domain} dataset {loc.name!r}, rewards of "
                f"{task!r}; infos hold physics, discount and every task's reward.",
                jpeg_encoding=False)
            batch: list[Any] = []
            for buf in it:  # stream: a pixel episode is tens of MB
                batch.append(buf)
                if len(batch) >= 16:
                    ds.update_dataset_from_buffer(batch)
                    batch = []
            if batch:
                ds.update_dataset_from_buffer(batch)
    except BaseException:
        # A half-written dataset would load as a smaller one: remove it, restore the old one.
        shutil.rmtree(target, ignore_errors=True)
        if backup.exists():
            backup.rename(target)
        raise
    finally:
        env.close()
        if frames_ds is not None:
            frames_ds.close()
    shutil.rmtree(backup, ignore_errors=True)
    return ExportReport(dataset_id, target, len(paths), counts["steps"], eid,
                        counts["relabelled"])


# -- import ----------------------------------------------------------------------------------
def _srcp_spec_kwargs(spec) -> Mapping[str, Any] | None:
    if spec is None or not str(spec.entry_point).startswith("srcp_gym."):
        return None
    return spec.kwargs


def import_minari(dataset_id: str, *, out: str | os.PathLike | None = None,
                  root: str | os.PathLike | None = None, name: str | None = None,
                  domain: str | None = None, overwrite: bool = False) -> ImportReport:
    """Read the Minari dataset ``dataset_id`` into an ExORL buffer
    (``<root>/<domain>/<name>/buffer`` or ``<out>/buffer``). All episodes are written into a
    hidden folder first and renamed into place, so a failed import leaves nothing behind."""
    from .. import rendering
    from ..domains import get_domain_class, make_domain
    from .domain_fit import check_episode, record_domain

    minari = _minari()
    check_dataset_id(dataset_id)
    if name is None:
        name = dataset_id.rsplit("/", 1)[-1]
    dataset_name(name)  # before any reading: the rule of every dataset name
    if not minari_path(dataset_id).exists():
        raise DatasetNotFoundError(
            f"No Minari dataset {dataset_id!r} under {minari_path('')} "
            "($MINARI_DATASETS_PATH, default ~/.minari/datasets); `minari list local` shows "
            "what is there.")
    try:
        ds = minari.load_dataset(dataset_id)
    except Exception as exc:  # noqa: BLE001 - Minari raises many kinds for damaged files
        raise CorruptEpisodeError(f"Minari dataset {dataset_id!r} cannot be read "
                                  f"({type(exc).__name__}: {exc}).") from exc
    kwargs = _srcp_spec_kwargs(ds.env_spec)
    domain = domain or (kwargs or {}).get("domain")
    if domain is None:
        raise DatasetError(f"Minari dataset {dataset_id!r} was not made from an srcp env "
                           f"(env spec: {getattr(ds.env_spec, 'id', None)}); pass --domain.")
    cls = get_domain_class(domain)
    directory = collection_directory(domain, name, out, root)
    buffer = directory / BUFFER_DIR
    if scan_buffer(buffer) and not overwrite:
        raise DatasetError(f"{buffer} already holds episodes; pass --overwrite to replace "
                           "them, or choose another --out / name.")
    pixels = len(ds.observation_space.shape or ()) == 3
    rendering.ensure_gl_backend()
    domain_obj = None
    tmp = directory / f".{BUFFER_DIR}.import-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    created = [p for p in (directory, *directory.parents) if not p.exists()]
    steps = 0
    try:
        for k, episode in enumerate(ds.iterate_episodes()):
            infos = episode.infos or {}
            where = f"Minari dataset {dataset_id!r}, episode {episode.id}"
            if "physics" not in infos:
                raise DatasetError(
                    f"{where} has no physics states in its infos, so it cannot be relabelled "
                    "for other tasks or rendered to pixels; srcp can only import datasets "
                    "exported by `srcp export-minari` (or others whose infos hold 'physics').")
            physics = np.asarray(infos["physics"], np.float64)
            n = len(episode.rewards) + 1
            if physics.shape[:1] != (n,):
                raise CorruptEpisodeError(f"{where}: {len(physics)} physics rows for {n - 1} "
                                          f"steps (expected {n}, the reset included).")
            if not np.isfinite(physics).all():  # pretrain would refuse it later
                raise CorruptEpisodeError(f"{where}: its physics states hold NaN or inf, so "
                                          "they cannot be rendered or relabelled.")
            action = np.asarray(episode.actions, np.float32)
            action = np.concatenate([np.zeros((1, *action.shape[1:]), np.float32), action])
            if pixels or "state" in infos:
                state = infos.get("state")
                if state is None:  # recompute the state observation from physics
                    domain_obj = domain_obj or make_domain(domain)
                    state = np.stack([_observe(domain_obj, p) for p in physics])
            else:
                state = episode.observations
            row: dict[str, np.ndarray] = {
                "observation": np.asarray(state, np.float32), "action": action,
                "reward": np.concatenate([[0.0], episode.rewards]).astype(np.float32),
                "physics": physics}
            discount = infos.get("discount")
            if discount is None:
                discount = np.concatenate([[1.0], 1.0 - np.asarray(episode.terminations, float)])
            row["discount"] = np.asarray(discount, np.float32)
            rewards = infos.get("task_rewards") or {}
            if any(t not in rewards for t in cls.tasks):
                domain_obj = domain_obj or make_domain(domain)
                rewards = _episode_rewards(domain_obj, physics, action)
            for t in cls.tasks:
                row[TASK_REWARD_PREFIX + t] = np.asarray(rewards[t], np.float32)
                if row[TASK_REWARD_PREFIX + t].shape != (n,):
                    raise CorruptEpisodeError(
                        f"{where}: task_rewards[{t!r}] holds "
                        f"{row[TASK_REWARD_PREFIX + t].size} values for {n} rows (the reset "
                        "included).")
            check_episode(Path(where), {key: v.shape for key, v in row.items()}, domain, True)
            try:
                write_episode(tmp, k, row)
            except ValueError as exc:
                raise CorruptEpisodeError(f"{where}: {exc}") from exc
            steps += n - 1
        if not steps:
            raise DatasetError(f"Minari dataset {dataset_id!r} has no episodes.")
        old = directory / f".{BUFFER_DIR}.old-{os.getpid()}"
        if buffer.exists():
            buffer.rename(old)  # only reached with --overwrite or an empty buffer
        tmp.rename(buffer)
        shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        for folder in created:  # a failed import leaves no empty dataset folder either
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    record_domain(directory, domain)
    return ImportReport(dataset_id, buffer, k + 1, steps, domain)


def _observe(domain_obj, physics: np.ndarray) -> np.ndarray:
    domain_obj.set_state(physics)
    return np.asarray(domain_obj.observation(), np.float32)
