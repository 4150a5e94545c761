"""ExORL's on-disk episode format, read and written.

``<root>/<domain>/<algo>/buffer/<timestamp>_<index>_<length>.npz``, one episode per file,
written with ``np.savez_compressed``. Keys: ``observation`` (state observations, float32),
``action`` (float32), ``reward`` and ``discount`` (float32, shape ``(T, 1)``) and ``physics``
(``physics.get_state()``, float64), each with ``T = length + 1`` rows. Row 0 is the reset
step: its action and reward are dummies. Transition ``i`` (1 <= i <= length) is
``(observation[i-1], action[i], reward[i], discount[i], observation[i])``.

Files we write add one ``task_reward_<task>`` key per task (the live reward of every task of
the domain at that step, row 0 included); ExORL's and URLB's loaders ignore extra keys.

**Corrupt files.** A file that cannot be read (truncated or damaged zip, undecodable array),
whose arrays disagree in length, whose length differs from the one in its name, whose name is
not ``<timestamp>_<index>_<length>.npz``, or whose widths do not fit the domain (given as
``domain=``; without it, the other episodes' widths) is *corrupt*. When *every* file has
another domain's widths, loading raises :class:`DatasetMismatchError` naming the domain the
data fits. With ``on_corrupt="warn"`` (the default) corrupt files are skipped and one
:class:`CorruptEpisodeWarning` says how many and names the first few; with ``"raise"`` the
first one raises :class:`CorruptEpisodeError` naming the file and the reason. A buffer where
every file is corrupt always raises.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import os
import re
import warnings
import zipfile
import zlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import CorruptEpisodeError, CorruptEpisodeWarning, DatasetError, DatasetNotFoundError

CORE_KEYS = ("observation", "action", "reward", "discount", "physics")
TASK_REWARD_PREFIX = "task_reward_"
_NAME_RE = re.compile(r"^(?P<stamp>[^_]+)_(?P<index>\d+)_(?P<length>\d+)\.npz$")
_DTYPES = {"observation": np.float32, "action": np.float32, "reward": np.float32,
           "discount": np.float32, "physics": np.float64}
ON_CORRUPT = ("warn", "raise")
_READ_ERRORS = (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error,
                RuntimeError)


@dataclass(frozen=True)
class EpisodeFile:
    """One episode file of a buffer (``length`` transitions, ``length + 1`` steps)."""

    path: Path
    index: int
    length: int
    size: int

    @property
    def name(self) -> str:
        return self.path.name

    @property
    def n_steps(self) -> int:
        return self.length + 1


def episode_file_name(index: int, length: int, timestamp: str | None = None) -> str:
    """ExORL's name: ``<%Y%m%dT%H%M%S>_<index>_<length>.npz`` (length = transitions)."""
    stamp = timestamp or _dt.datetime.now().strftime("%Y%m%dT%H%M%S")
    return f"{stamp}_{int(index)}_{int(length)}.npz"


def parse_episode_file_name(name: str) -> tuple[int, int] | None:
    """``(index, length)`` from an ExORL file name, or None when it does not parse."""
    m = _NAME_RE.match(name)
    return (int(m["index"]), int(m["length"])) if m else None


def write_episode(buffer_dir: str | os.PathLike, index: int, episode: Mapping[str, np.ndarray],
                  timestamp: str | None = None) -> Path:
    """Write one episode atomically (temporary file, then rename) in ExORL's format.

    ``episode`` holds at least ``observation`` and ``action``; rows must agree. ``reward`` and
    ``discount`` default to 0 and 1 and are stored as ``(T, 1)`` like ExORL's.
    """
    buffer_dir = Path(buffer_dir)
    buffer_dir.mkdir(parents=True, exist_ok=True)
    arrays = _episode_for_writing(episode)
    length = len(arrays["observation"]) - 1
    path = buffer_dir / episode_file_name(index, length, timestamp)
    tmp = buffer_dir / f".{path.name}.{os.getpid()}.tmp"
    try:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def _episode_for_writing(episode: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    for key in ("observation", "action"):
        if key not in episode:
            raise ValueError(f"An episode needs an {key!r} array.")
    n = len(episode["observation"])
    if n < 2:
        raise ValueError("An episode needs the reset step and at least one transition.")
    out: dict[str, np.ndarray] = {}
    for key in CORE_KEYS:
        if key in episode:
            value = np.asarray(episode[key], dtype=_DTYPES[key])
        elif key == "reward":
            value = np.zeros(n, np.float32)
        elif key == "discount":
            value = np.ones(n, np.float32)
        else:
            continue
        if key in ("reward", "discount"):
            value = value.reshape(n, 1)
        out[key] = value
    for key in sorted(set(episode) - set(CORE_KEYS)):
        value = np.asarray(episode[key])
        out[key] = value.astype(np.float32).reshape(n, 1) if key.startswith(
            TASK_REWARD_PREFIX) else value
    for key, value in out.items():
        if len(value) != n:
            raise ValueError(f"Episode array {key!r} has {len(value)} rows, observation has {n}.")
    return out


def scan_buffer(buffer_dir: str | os.PathLike) -> list[Path]:
    """All ``*.npz`` files of a buffer directory, in name order (no reading)."""
    buffer_dir = Path(buffer_dir)
    if not buffer_dir.is_dir():
        return []
    return sorted(p for p in buffer_dir.glob("*.npz") if p.is_file())


def episode_index_of(path: Path) -> tuple[int, str]:
    parsed = parse_episode_file_name(path.name)
    return (parsed[0] if parsed else -1, path.name)


def read_episode(path: str | os.PathLike, keys: Iterable[str] | None = None
                 ) -> dict[str, np.ndarray]:
    """Read (some keys of) one episode file, checked; raise CorruptEpisodeError if unreadable.

    Missing keys are simply absent from the result; ``reward``/``discount`` come back flat.
    """
    path = Path(path)
    parsed = parse_episode_file_name(path.name)
    if parsed is None:
        raise CorruptEpisodeError(
            f"{path}: file name is not ExORL's <timestamp>_<index>_<length>.npz.")
    try:
        with open(path, "rb") as f, np.load(f, allow_pickle=False) as npz:
            wanted = list(npz.files) if keys is None else [k for k in keys if k in npz.files]
            out = {k: npz[k] for k in wanted}
    except _READ_ERRORS as exc:
        raise CorruptEpisodeError(
            f"{path}: cannot be read ({type(exc).__name__}: {exc}); the file is truncated or "
            "damaged. Delete it (or re-download / re-collect it).") from exc
    n = parsed[1] + 1
    for key, value in list(out.items()):
        if value.ndim == 0 or len(value) != n:
            got = "a scalar" if value.ndim == 0 else f"{len(value)} rows"
            raise CorruptEpisodeError(
                f"{path}: {key!r} has {got} but the file name says {n - 1} transitions "
                f"({n} rows).")
        if key in _DTYPES:
            value = value.astype(_DTYPES[key], copy=False)
            if key in ("reward", "discount"):
                value = value.reshape(n, -1)[:, 0]
            elif value.ndim == 1:
                value = value.reshape(n, 1)
        out[key] = value
    return out


def array_shapes(path: Path, keys: Iterable[str]) -> dict[str, tuple[int, ...]]:
    """Shapes of some arrays of an ``.npz`` from their ``.npy`` headers (a few bytes each)."""
    out: dict[str, tuple[int, ...]] = {}
    keys = list(keys)
    if not keys:
        return out
    try:
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
            for key in keys:
                if f"{key}.npy" in names:
                    with z.open(f"{key}.npy") as f:
                        major, _ = np.lib.format.read_magic(f)
                        read = (np.lib.format.read_array_header_1_0 if major == 1
                                else np.lib.format.read_array_header_2_0)
                        shape, _, _ = read(f)
                        out[key] = tuple(shape)
    except _READ_ERRORS as exc:
        raise CorruptEpisodeError(f"{path}: cannot be read ({type(exc).__name__}: {exc}); "
                                  "the file is truncated or damaged.") from exc
    return out


@dataclass
class LoadedBuffer:
    """The episodes of a buffer that could be read, with the requested arrays per episode."""

    files: list[EpisodeFile]
    arrays: dict[str, list[np.ndarray]]
    skipped: list[tuple[Path, str]]
    missing_keys: dict[str, list[Path]]

    def fingerprint(self) -> str:
        return fingerprint(self.files)


def fingerprint(files: Sequence[EpisodeFile]) -> str:
    """A digest of the episode list (names and sizes): caches are valid for one fingerprint."""
    h = hashlib.sha1()
    for f in files:
        h.update(f"{f.name}:{f.size};".encode())
    return h.hexdigest()


def load_buffer(buffer_dir: str | os.PathLike, keys: Sequence[str],
                on_corrupt: str = "warn", required: Sequence[str] = ("action",),
                progress: bool = False, keep: bool = True,
                only: set[str] | None = None, domain: str | None = None,
                need_observation: bool = False, check: Sequence[str] = ()) -> LoadedBuffer:
    """Read ``keys`` of every episode of a buffer, applying the corrupt-file policy.

    ``required`` keys missing from a file make it corrupt; other missing keys are reported in
    ``missing_keys`` (the caller decides, e.g. "no physics, cannot render"). ``keep=False``
    only checks the arrays (``arrays`` then stays empty), to validate without holding them.
    ``only`` restricts reading to those file names. ``arrays[key]`` is aligned with ``files``
    and holds None for an episode without that key. ``domain`` checks every episode's widths
    against that domain's (see :mod:`srcp_gym.datasets.domain_fit`; the observation is read
    for the check even when not in ``keys``). ``check`` keys are read to be checked
    (finite values) but not kept; the other width keys are checked from headers only.
    """
    from .domain_fit import WIDTH_KEYS, check_episode, mismatch_error

    if on_corrupt not in ON_CORRUPT:
        raise ValueError(f"on_corrupt must be one of {list(ON_CORRUPT)}, got {on_corrupt!r}.")
    paths = sorted(scan_buffer(buffer_dir), key=episode_index_of)
    if only is not None:
        paths = [p for p in paths if p.name in only]
    if not paths:
        raise DatasetNotFoundError(f"No episode files (*.npz) in {buffer_dir}.")
    files: list[EpisodeFile] = []
    arrays: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    skipped: list[tuple[Path, str]] = []
    missing: dict[str, list[Path]] = {}
    widths: dict[str, tuple[int, ...]] = {}
    read_keys = [*keys, *(k for k in check if k not in keys)]
    header_keys = [] if domain is None else [k for k in WIDTH_KEYS if k not in read_keys]
    mismatched: list[dict[str, int]] = []
    iterator: Iterable[Path] = paths
    if progress and len(paths) > 200:
        from tqdm.auto import tqdm

        iterator = tqdm(paths, desc="loading episodes", unit="ep")
    for path in iterator:
        try:
            episode = read_episode(path, read_keys)
            for key in required:
                if key not in episode:
                    raise CorruptEpisodeError(f"{path}: has no {key!r} array.")
            if domain is not None:
                shapes = {k: v.shape for k, v in episode.items()}
                shapes.update(array_shapes(path, header_keys))  # headers only: no decompressing
                check_episode(path, shapes, domain, need_observation)
            for key, value in episode.items():
                shape = value.shape[1:]
                if widths.setdefault(key, shape) != shape:
                    raise CorruptEpisodeError(
                        f"{path}: {key!r} rows have shape {shape} but earlier episodes have "
                        f"{widths[key]}.")
                if np.issubdtype(value.dtype, np.floating) and key in (
                        "observation", "physics", "action") and not np.isfinite(value).all():
                    raise CorruptEpisodeError(
                        f"{path}: {key!r} holds NaN or infinite values (first at row "
                        f"{int(np.argwhere(~np.isfinite(value))[0][0])}).")
        except CorruptEpisodeError as exc:
            if hasattr(exc, "widths"):
                mismatched.append(exc.widths)
            if on_corrupt == "raise":
                raise
            skipped.append((path, str(exc)))
            continue
        episode = {k: v for k, v in episode.items() if k in keys}
        index, length = parse_episode_file_name(path.name)  # type: ignore[misc]
        files.append(EpisodeFile(path, index, length, path.stat().st_size))
        for key in keys:
            if key not in episode:
                missing.setdefault(key, []).append(path)
            if keep:
                arrays[key].append(episode.get(key))
    if not files and domain is not None and len(mismatched) == len(paths):
        raise mismatch_error(buffer_dir, domain, mismatched[0])
    if not files:
        raise CorruptEpisodeError(
            f"None of the {len(paths)} episode files in {buffer_dir} could be read; first "
            f"problem: {skipped[0][1]}")
    if skipped:
        shown = "; ".join(msg for _, msg in skipped[:3])
        more = f" (and {len(skipped) - 3} more)" if len(skipped) > 3 else ""
        warnings.warn(
            f"Skipped {len(skipped)} corrupt episode file(s) of {len(paths)} in {buffer_dir}: "
            f"{shown}{more}. Pass on_corrupt='raise' to stop instead.",
            CorruptEpisodeWarning, stacklevel=3)
    return LoadedBuffer(files, arrays, skipped, missing)


def require_key(buffer: LoadedBuffer, key: str, purpose: str) -> None:
    """Raise a clear error when some episodes lack ``key`` (e.g. physics, needed to render)."""
    lacking = buffer.missing_keys.get(key, [])
    if lacking:
        raise DatasetError(
            f"{len(lacking)} of {len(buffer.files)} episodes have no {key!r} array, so the "
            f"dataset cannot be {purpose} (first: {lacking[0]}). ExORL-format files need the "
            f"'{key}' key: collect with `srcp collect`, which stores it, or use ExORL's files "
            "as distributed.")
