"""Incremental replay-buffer checkpoints for online collection.

The replay buffer of an online collection holds the transitions of the episodes it wrote as
ExORL files. A checkpoint stores the buffer object without its row arrays (a small pickle)
and one *segment* per checkpoint: only the rows of the episodes collected since the previous
checkpoint that the episode files do not determine (e.g. DIAYN's skills). A field is left out
of a segment only when the episode files give it back bit for bit, so resuming (the rows
refilled from the episode files and the segments) restores exactly the buffer that was saved,
while each transition is written once, not at every checkpoint.
"""

from __future__ import annotations

import pickle
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.buffers import ReplayBuffer

from srcp_gym.atomic import atomic_path
from srcp_gym.datasets.errors import DatasetError
from srcp_gym.datasets.exorl import parse_episode_file_name, read_episode, scan_buffer

SEGMENT_DIR = "replay"
STATE_FILE = "replay_state.pkl"
_EPISODE_KEYS = ("observation", "action", "discount")


def row_fields(buffer: ReplayBuffer) -> list[str]:
    """Attributes holding one row per buffer slot, ``(buffer_size, n_envs, ...)`` arrays."""
    return [k for k, v in vars(buffer).items() if isinstance(v, np.ndarray) and v.ndim >= 2
            and v.shape[:2] == (buffer.buffer_size, buffer.n_envs)]


def derived_rows(episodes: Sequence[Mapping[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """The rows SB3 stores for these episodes (one env, reward-free) as far as ExORL files
    determine them: row 0 of a file is the reset, row ``t + 1`` the action taken at step t
    and the state it led to."""
    parts: dict[str, list[np.ndarray]] = {k: [] for k in (
        "observations", "next_observations", "actions", "rewards", "dones", "timeouts")}
    for ep in episodes:
        obs, n = ep["observation"], len(ep["action"]) - 1
        end = np.zeros(n, np.float32)
        end[-1] = 1.0
        parts["observations"].append(obs[:-1])
        parts["next_observations"].append(obs[1:])
        parts["actions"].append(ep["action"][1:])
        parts["rewards"].append(np.zeros(n, np.float32))  # the recorder gives the learner 0
        parts["dones"].append(end)
        parts["timeouts"].append(end * float(ep["discount"][-1] == 1.0))  # truncated
    return {k: np.concatenate(v) for k, v in parts.items()}


def _fit(derived: np.ndarray, like: np.ndarray) -> np.ndarray | None:
    """``derived`` in the layout and dtype of the buffer rows ``like``, or None."""
    if derived.size != like.size:
        return None
    return np.ascontiguousarray(derived.reshape(like.shape).astype(like.dtype, copy=False))


def _episode_paths(buffer_dir: Path, first: int, stop: int) -> list[Path]:
    by_index = {}
    for path in scan_buffer(buffer_dir):
        parsed = parse_episode_file_name(path.name)
        if parsed is not None and first <= parsed[0] < stop:
            by_index[parsed[0]] = path
    missing = [i for i in range(first, stop) if i not in by_index]
    if missing:
        raise DatasetError(f"{buffer_dir} lacks episode {missing[0]}, which the checkpoint's "
                           "replay buffer is rebuilt from; delete the checkpoint folder and the "
                           "episodes to collect again.")
    return [by_index[i] for i in range(first, stop)]


def _read_rows(buffer_dir: Path, episodes: Sequence[int], keep: int) -> dict[str, np.ndarray]:
    """The derivable rows of episodes ``[episodes[0], episodes[1])``, their last ``keep``."""
    data = [read_episode(p, _EPISODE_KEYS) for p in _episode_paths(buffer_dir, *episodes)]
    return {k: v[len(v) - keep:] for k, v in derived_rows(data).items()} if data else {}


def _rows(start: int, stop: int, size: int) -> np.ndarray:
    """Buffer slots of the transitions ``start:stop`` (transition g lives in slot g % size)."""
    return np.arange(start, stop) % size


def save_segment(buffer: ReplayBuffer, directory: Path, buffer_dir: Path, start: int,
                 stop: int, episodes: tuple[int, int]) -> dict[str, Any]:
    """Write the rows of transitions ``start:stop`` (episodes ``episodes[0]:episodes[1]``)
    that the episode files do not give back; return the segment's record."""
    if buffer.n_envs != 1:
        raise ValueError("Incremental replay checkpoints support one environment.")
    first = max(start, stop - buffer.buffer_size)  # older rows are overwritten already
    slots = _rows(first, stop, buffer.buffer_size)
    derived = _read_rows(buffer_dir, episodes, stop - first)
    if derived and len(derived["dones"]) != stop - first:
        derived = {}  # the episodes are not these transitions: store every row
    stored, kept = {}, []
    for name in row_fields(buffer):
        rows = np.ascontiguousarray(getattr(buffer, name)[slots])
        guess = _fit(derived[name], rows) if name in derived else None
        if guess is not None and guess.tobytes() == rows.tobytes():
            kept.append(name)
        else:
            stored[name] = rows
    path = directory / SEGMENT_DIR / f"rows_{start:012d}_{stop:012d}.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path, keep_suffix=True) as tmp, open(tmp, "wb") as f:
        np.savez(f, **stored)
    return {"file": path.name, "start": int(start), "stop": int(stop),
            "episodes": [int(e) for e in episodes], "derived": kept}


def save_state(buffer: ReplayBuffer, path: Path) -> None:
    """Pickle ``buffer`` without its row arrays (their shape and dtype stand in for them)."""
    state = dict(vars(buffer))
    for name in row_fields(buffer):
        state[name] = ("rows", state[name].shape, state[name].dtype.str)
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        pickle.dump((type(buffer), state), f, protocol=pickle.HIGHEST_PROTOCOL)


def live_segments(segments: Sequence[Mapping[str, Any]], stop: int,
                  size: int) -> list[dict[str, Any]]:
    """The segments that still hold rows of the buffer after ``stop`` transitions."""
    return [dict(s) for s in segments if s["stop"] > stop - size]


def load_buffer(directory: Path, state_path: Path, buffer_dir: Path,
                segments: Sequence[Mapping[str, Any]], stop: int) -> ReplayBuffer:
    """The buffer :func:`save_state` and :func:`save_segment` saved after ``stop``
    transitions, refilled from the episode files and the segments."""
    with open(state_path, "rb") as f:
        cls, state = pickle.load(f)
    buffer = cls.__new__(cls)
    for name, value in state.items():
        if isinstance(value, tuple) and len(value) == 3 and value[0] == "rows":
            state[name] = np.zeros(value[1], np.dtype(value[2]))  # as SB3 allocates them
    vars(buffer).update(state)
    covered = max(0, stop - buffer.buffer_size)
    for seg in sorted(segments, key=lambda s: s["start"]):
        first = max(seg["start"], stop - buffer.buffer_size)
        if seg["start"] > covered or seg["stop"] <= first:
            raise DatasetError(f"{directory}: the replay segments do not cover transitions "
                               f"{covered}:{stop}; delete the checkpoint folder and the "
                               "episodes to collect again.")
        slots = _rows(first, seg["stop"], buffer.buffer_size)
        derived = _read_rows(buffer_dir, seg["episodes"], seg["stop"] - first) \
            if seg["derived"] else {}
        with np.load(directory / SEGMENT_DIR / seg["file"]) as stored:
            for name in row_fields(buffer):
                rows = getattr(buffer, name)
                # a segment's stored rows start where it began, or buffer_size before its end
                source = derived[name] if name in seg["derived"] else \
                    stored[name][len(stored[name]) - len(slots):]
                rows[slots] = _fit(source, rows[slots])
        covered = seg["stop"]
    if covered != stop:
        raise DatasetError(f"{directory}: the replay segments end at transition {covered}, "
                           f"not {stop}; delete the checkpoint folder and the episodes to "
                           "collect again.")
    return buffer


def remove_other_segments(directory: Path, segments: Sequence[Mapping[str, Any]]) -> None:
    keep = {s["file"] for s in segments}
    for path in (directory / SEGMENT_DIR).glob("rows_*.npz"):
        if path.name not in keep:
            path.unlink(missing_ok=True)
