"""`OfflineDataset`: a reward-free dataset ready for offline training, and `load_dataset`."""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .domain_fit import DOMAIN_RECORD, record_domain, recorded_domain
from .errors import (
    CorruptEpisodeWarning,
    DatasetError,
    DatasetMismatchError,
    DatasetNotFoundError,
)
from .exorl import EpisodeFile, fingerprint, load_buffer, scan_buffer
from .frames import (
    ArrayFrames,
    default_settings,
    describe,
    normalize_settings,
    open_store,
    render_frames,
)
from .paths import ENV_VAR, DatasetLocation, default_root, locate
from .relabel import load_cached_rewards, relabel_episode, relabel_files, save_cached_rewards
from .sampler import EpisodeIndex

OBS_TYPES = ("pixels", "states")


class OfflineDataset:
    """Episodes of one domain, sampled for training and relabelled for any task.

    Rows are the dataset's steps, episodes concatenated, reset steps included; transition
    ``t`` goes from row ``c`` to ``c + 1`` of one episode. Pixel observations are stacks of
    ``frame_stack`` frames, channel-first, oldest first, ``(3 * frame_stack, H, W)`` uint8,
    clamped at the episode start; state observations are the stored float32 vectors (not
    stacked: ``frame_stack`` only applies to pixels).
    """

    def __init__(self, *, domain: str, obs_type: str, lengths: Sequence[int], action: np.ndarray,
                 discount: np.ndarray | None = None, reward: np.ndarray | None = None,
                 observation: np.ndarray | None = None, frames: ArrayFrames | None = None,
                 frame_stack: int = 3, render_settings: Mapping[str, Any] | None = None,
                 files: Sequence[EpisodeFile] | None = None,
                 location: DatasetLocation | None = None,
                 physics: Sequence[np.ndarray] | None = None, workers: int | None = 0,
                 progress: bool = True):
        from ..domains import get_domain_class

        if obs_type not in OBS_TYPES:
            raise ValueError(f"Unknown obs_type {obs_type!r}; valid values are {list(OBS_TYPES)}.")
        self._domain_cls = get_domain_class(domain)
        self.domain = domain
        self.obs_type = obs_type
        self.tasks = tuple(self._domain_cls.tasks)
        self.index = EpisodeIndex(lengths)
        n = self.index.n_steps
        self.action = np.ascontiguousarray(action, dtype=np.float32)
        if self.action.ndim != 2 or len(self.action) != n:
            raise ValueError(f"action must be ({n}, A) for {n} rows, got {self.action.shape}.")
        self.discount = (np.ones(n, np.float32) if discount is None
                         else np.asarray(discount, np.float32).reshape(n))
        self.reward = (np.zeros(n, np.float32) if reward is None
                       else np.asarray(reward, np.float32).reshape(n))
        self.action_dim = int(self.action.shape[1])
        self.n_episodes = self.index.n_episodes
        self.n_transitions = self.index.n_transitions
        self.frame_stack = int(frame_stack)
        if self.frame_stack < 1:
            raise ValueError(f"frame_stack must be >= 1, got {frame_stack}.")
        self.files = list(files) if files is not None else None
        self.location = location
        self._physics = list(physics) if physics is not None else None
        self.workers = workers
        self.progress = progress
        self._rewards: dict[str, np.ndarray] = {}
        if obs_type == "pixels":
            if frames is None:
                raise ValueError("A pixel dataset needs frames.")
            if len(frames) != n:
                raise ValueError(f"{len(frames)} frames for {n} dataset rows.")
            if render_settings is None:
                raise ValueError("A pixel dataset needs the render settings of its frames.")
            self.render_settings: dict[str, Any] | None = normalize_settings(render_settings)
            if self.render_settings["domain"] != domain:
                raise DatasetMismatchError(
                    f"Frames of domain {self.render_settings['domain']!r} for a {domain!r} "
                    "dataset.")
            self.frames: ArrayFrames | None = frames
            self.observation = None
            self.observation_shape: tuple[int, ...] = (3 * self.frame_stack,
                                                       *frames.frame_shape[1:])
        else:
            if observation is None:
                raise ValueError("A state dataset needs observations.")
            self.observation = np.ascontiguousarray(observation, dtype=np.float32)
            if self.observation.ndim != 2 or len(self.observation) != n:
                raise ValueError(f"observation must be ({n}, D), got {self.observation.shape}.")
            self.frames = None
            self.render_settings = None
            self.observation_shape = (int(self.observation.shape[1]),)

    # -- construction --------------------------------------------------------------------------
    @classmethod
    def from_arrays(cls, domain: str, episodes: Sequence[Mapping[str, np.ndarray]],
                    obs_type: str = "states", frames: Sequence[np.ndarray] | None = None,
                    render_settings: Mapping[str, Any] | None = None, frame_stack: int = 3
                    ) -> OfflineDataset:
        """A dataset from in-memory ExORL-style episodes (dicts with ``observation``,
        ``action``, optional ``reward``/``discount``/``physics``).

        For pixels give ``frames``: one ``(T, H, W, 3)`` or ``(T, 3, H, W)`` uint8 array per
        episode (T = its number of rows), and the ``render_settings`` they were made with
        (default: the domain's camera, 64 px, default look).
        """
        if not episodes:
            raise ValueError("from_arrays needs at least one episode.")
        lengths = [len(ep["action"]) - 1 for ep in episodes]

        def cat(key, default=None):
            parts = [ep.get(key) for ep in episodes]
            if any(p is None for p in parts):
                return default
            return np.concatenate([np.asarray(p).reshape(len(p), -1) for p in parts])

        physics = [np.asarray(ep["physics"]) for ep in episodes] \
            if all("physics" in ep for ep in episodes) else None
        store = None
        if obs_type == "pixels":
            if frames is None:
                raise ValueError("A pixel dataset needs frames (one array per episode).")
            chw = [f if f.shape[1] == 3 else np.asarray(f).transpose(0, 3, 1, 2) for f in frames]
            for f, n in zip(chw, lengths):
                if len(f) != n + 1:
                    raise ValueError(f"An episode of {n + 1} rows has {len(f)} frames.")
            stacked = np.ascontiguousarray(np.concatenate(chw), dtype=np.uint8)
            settings = render_settings or default_settings(domain, stacked.shape[-1])
            store = ArrayFrames(stacked, settings)
            render_settings = settings
        observation = cat("observation") if obs_type == "states" else None
        return cls(domain=domain, obs_type=obs_type, lengths=lengths, action=cat("action"),
                   discount=cat("discount"), reward=cat("reward"), observation=observation,
                   frames=store, frame_stack=frame_stack, render_settings=render_settings,
                   physics=physics)

    # -- sampling ------------------------------------------------------------------------------
    @property
    def n_steps(self) -> int:
        return self.index.n_steps

    def observations(self, rows: np.ndarray, starts: np.ndarray) -> np.ndarray:
        """Observations at dataset rows (stacks clamped at ``starts`` for pixels)."""
        rows = np.asarray(rows, dtype=np.int64)
        if self.obs_type == "states":
            return self.observation[rows]
        stack = EpisodeIndex.stack(rows, np.asarray(starts, dtype=np.int64), self.frame_stack)
        out = self.frames.gather(stack)  # (B, k, 3, H, W)
        return out.reshape(len(rows), *self.observation_shape)

    def sample(self, batch_size: int, rng: np.random.Generator, p_randomgoal: float = 0.375,
               future_discount: float = 0.99, *, action_horizon: int | None = None,
               negative_window: int | None = None) -> dict[str, np.ndarray]:
        """One training batch.

        Keys: ``obs``, ``action``, ``next_obs``, ``discount`` (of the transition),
        ``future_obs`` (the observation ``Geometric(1 - future_discount)`` >= 1 steps later,
        clipped to the episode end) and ``goal`` (a uniformly random dataset observation with
        probability ``p_randomgoal``, else ``future_obs``). Pixels are uint8
        ``(B, 3 * frame_stack, H, W)``, states float32 ``(B, D)``; action ``(B, A)`` and
        discount ``(B,)`` float32. Reproducible for a seeded Generator.

        ``action_horizon=K`` (TACO's temporal contrast) draws only transitions with ``K``
        steps left in their episode (ValueError if no episode has ``K`` transitions) and adds
        ``action_seq`` float32 ``(B, K, A)`` = ``a_t .. a_{t+K-1}`` (``action_seq[:, 0] ==
        action``) and ``obs_k`` = the observation ``K`` steps after ``obs``.
        ``negative_window=W`` (Premier-TACO) also adds ``negative_obs``: one observation of
        the same episode within ``W`` steps of ``obs_k``, never ``obs_k`` itself (see
        :meth:`EpisodeIndex.sample`). Without ``action_horizon`` the batch is unchanged.
        """
        ix = self.index.sample(batch_size, rng, p_randomgoal, future_discount,
                               action_horizon=action_horizon, negative_window=negative_window)
        rows = [ix.obs, ix.obs + 1, ix.future, ix.goal]
        starts = [ix.start, ix.start, ix.start, ix.goal_start]
        for extra in (ix.obs_k, ix.negative):
            if extra is not None:
                rows.append(extra)
                starts.append(ix.start)
        b = len(ix.obs)
        # One read for all observations: shared frames are fetched once.
        obs = self.observations(np.stack(rows).reshape(-1), np.stack(starts).reshape(-1))
        obs = obs.reshape(len(rows), b, *self.observation_shape)
        batch = {
            "obs": obs[0],
            "action": self.action[ix.obs + 1],
            "next_obs": obs[1],
            "discount": self.discount[ix.obs + 1],
            "future_obs": obs[2],
            "goal": obs[3],
        }
        if ix.obs_k is not None:
            batch["action_seq"] = self.action[ix.obs[:, None] + 1 + np.arange(action_horizon)]
            batch["obs_k"] = obs[4]
        if ix.negative is not None:
            batch["negative_obs"] = obs[5]
        return batch

    # -- rewards -------------------------------------------------------------------------------
    def _check_task(self, task: str) -> None:
        if task not in self.tasks:
            raise ValueError(f"Unknown task {task!r} for domain {self.domain!r}; valid tasks are "
                             f"{list(self.tasks)}.")

    def relabel(self, task: str) -> np.ndarray:
        """Reward of every transition for ``task``, float32 ``(n_transitions,)``.

        Computed from the stored physics with the environments' reward code (all tasks in one
        pass), cached in memory and, for datasets on disk, in ``<dataset>/cache``.
        """
        self._check_task(task)
        if task not in self._rewards:
            self._rewards.update(self._compute_rewards())
        return self._rewards[task]

    def _compute_rewards(self) -> dict[str, np.ndarray]:
        cache_dir = self.location.cache if self.location is not None else None
        key = fingerprint(self.files) if self.files is not None else ""
        if self.files is not None:
            cached = load_cached_rewards(cache_dir, key, self.n_transitions)
            if cached is not None and set(cached) >= set(self.tasks):
                return cached
            rewards = relabel_files(self.files, self.domain, self.workers, self.progress)
            save_cached_rewards(cache_dir, key, rewards)
            return rewards
        if self._physics is None:
            raise DatasetError(
                "This dataset has no physics states, so rewards cannot be relabelled.")
        from ..domains import make_domain

        domain = make_domain(self.domain)
        parts = []
        for e, physics in enumerate(self._physics):
            lo = self.index.starts[e]
            action = self.action[lo:lo + self.index.steps[e]]
            parts.append(relabel_episode(domain, physics, action, f"episode {e}"))
        return {t: np.concatenate([p[t] for p in parts]) for t in self.tasks}

    def sample_labelled(self, n: int, task: str, rng: np.random.Generator
                        ) -> dict[str, np.ndarray]:
        """``n`` distinct random transitions with ``task``'s reward (for skill inference).

        Keys ``obs``, ``next_obs``, ``action``, ``reward`` (float32 ``(n,)``).
        """
        self._check_task(task)
        if int(n) != n or n < 1:
            raise ValueError(f"n must be a positive integer, got {n!r}.")
        if n > self.n_transitions:
            raise ValueError(f"Asked for {n} labelled transitions but the dataset has only "
                             f"{self.n_transitions}.")
        rewards = self.relabel(task)
        t = rng.choice(self.n_transitions, size=int(n), replace=False)
        rows, starts = self.index.transition_rows(t)
        return {
            "obs": self.observations(rows, starts),
            "next_obs": self.observations(rows + 1, starts),
            "action": self.action[rows + 1],
            "reward": rewards[t],
        }

    # -- D4RL-style view -----------------------------------------------------------------------
    def get_dataset(self, task: str | None = None) -> dict[str, Any]:
        """D4RL-style dict, one entry per transition: ``observations``, ``actions``,
        ``next_observations``, ``rewards`` (relabelled for ``task``, else the stored reward),
        ``terminals`` (all False: episodes only end by time limit), ``timeouts`` (True at each
        episode's last transition), plus ``episode_ids``.

        For pixels, ``observations`` / ``next_observations`` are lazy :class:`StackedFrames`
        (index them like arrays): materialising every stack of a large dataset would take
        (3 * frame_stack) times the frame store's size in RAM.
        """
        rows = self.index.all_transition_rows()
        episode = np.repeat(np.arange(self.n_episodes), self.index.lengths)
        timeouts = np.zeros(self.n_transitions, bool)
        timeouts[self.index.transition_starts + self.index.lengths - 1] = True
        rewards = self.relabel(task) if task is not None else self.reward[rows + 1]
        if self.obs_type == "pixels":
            obs: Any = StackedFrames(self, rows)
            next_obs: Any = StackedFrames(self, rows + 1, rows)
        else:
            obs, next_obs = self.observation[rows], self.observation[rows + 1]
        return {
            "observations": obs,
            "actions": self.action[rows + 1],
            "next_observations": next_obs,
            "rewards": np.asarray(rewards, np.float32),
            "terminals": np.zeros(self.n_transitions, bool),
            "timeouts": timeouts,
            "episode_ids": episode,
        }

    # -- compatibility -------------------------------------------------------------------------
    def check_env(self, env) -> None:
        """Raise ValueError (DatasetMismatchError) unless ``env`` produces this data's kind:
        same domain, action dimension, observation type and shape, and for pixels the same
        render settings (camera, size, look)."""
        base = getattr(env, "unwrapped", env)
        problems = []
        domain = getattr(getattr(base, "domain", None), "name", None)
        if domain is None:
            raise DatasetMismatchError(
                f"{type(base).__name__} is not an srcp_gym environment (no .domain).")
        if domain != self.domain:
            problems.append(f"domain: dataset {self.domain!r}, env {domain!r}")
        shape = getattr(env.action_space, "shape", None)
        if shape != (self.action_dim,):
            problems.append(f"action dimension: dataset {self.action_dim}, env "
                            f"{shape[0] if shape else shape}")
        obs_type = getattr(base, "obs_type", None)
        if obs_type != self.obs_type:
            problems.append(f"observation type: dataset {self.obs_type!r}, env {obs_type!r}")
        elif env.observation_space.shape != self.observation_shape:
            problems.append(f"observation shape: dataset {self.observation_shape}, env "
                            f"{env.observation_space.shape}")
        if self.obs_type == "pixels" and obs_type == "pixels":
            env_settings = normalize_settings(base.render_settings)
            if env_settings != self.render_settings:
                problems.append(f"render settings: frames rendered with "
                                f"{describe(self.render_settings)}, env renders with "
                                f"{describe(env_settings)} (render the dataset again with the "
                                "env's settings)")
        if problems:
            raise DatasetMismatchError("Dataset and environment do not match: "
                                       + "; ".join(problems) + ".")

    def close(self) -> None:
        if self.frames is not None:
            self.frames.close()

    def __deepcopy__(self, memo) -> OfflineDataset:
        # Read-only data (Gymnasium deep-copies env specs, whose kwargs may hold a dataset).
        return self

    def __repr__(self) -> str:
        where = f", at {self.location.directory}" if self.location else ""
        return (f"OfflineDataset({self.domain!r}, {self.obs_type!r}, {self.n_episodes} episodes, "
                f"{self.n_transitions} transitions{where})")


class StackedFrames:
    """Lazy per-transition pixel observations of a dataset (index with int, slice or array)."""

    def __init__(self, dataset: OfflineDataset, rows: np.ndarray, start_rows: np.ndarray | None
                 = None):
        self._ds = dataset
        self._rows = rows
        base = rows if start_rows is None else start_rows
        self._starts = dataset.index.starts[dataset.index.episode_of_step(base)]
        self.shape = (len(rows), *dataset.observation_shape)
        self.dtype = np.dtype(np.uint8)

    def __len__(self) -> int:
        return len(self._rows)

    def __getitem__(self, item) -> np.ndarray:
        if isinstance(item, (int, np.integer)):
            return self._ds.observations(self._rows[[item]], self._starts[[item]])[0]
        return self._ds.observations(self._rows[item], self._starts[item])

    def __array__(self, dtype=None, copy=None):
        out = self[:]
        return out.astype(dtype) if dtype is not None else out


# -- loading -----------------------------------------------------------------------------------
def not_found_message(loc: DatasetLocation, domain: str, name_or_path: str) -> str:
    root_note = (f"${ENV_VAR}={os.environ[ENV_VAR]}" if os.environ.get(ENV_VAR)
                 else f"${ENV_VAR} is not set, so the root is {default_root()}")
    looked = ", ".join(str(p) for p in loc.looked_in)
    return (
        f"No dataset {name_or_path!r} for domain {domain!r}: no episode files (*.npz) in "
        f"{looked} ({root_note}). To make one, run `srcp collect --domain {domain} --agent "
        f"random --episodes 100` (add `--name {loc.name}` or `--out DIR`). To use ExORL's data, "
        f"run `srcp download --domain {domain} --algo {loc.name}` (`srcp download --list` "
        f"lists them), or unzip ExORL's {domain}/<algo>.zip so that the files are at "
        f"<root>/{domain}/<algo>/buffer/*.npz, or pass the path of a buffer directory.")


def load_dataset(name_or_path: str | os.PathLike, domain: str, obs_type: str = "pixels", *,
                 root: str | os.PathLike | None = None,
                 render_settings: Mapping[str, Any] | None = None, image_size: int = 64,
                 camera_id: int | str | None = None, render_quality: str = "default",
                 frame_stack: int = 3, render: bool = False, workers: int | None = None,
                 on_corrupt: str = "warn", progress: bool = True,
                 work_dir: str | os.PathLike | None = None) -> OfflineDataset:
    """Load a dataset by name (``<root>/<domain>/<name>``, root ``$SRCP_DATA`` or
    ``~/.srcp/datasets``) or path.

    Pixel datasets use the frames rendered with ``render_settings`` (or ``image_size``,
    ``camera_id``, ``render_quality``); with ``render=True`` missing frames are rendered first
    (resumably, with ``workers`` processes), otherwise their absence is an error that says
    how to render them. Frames rendered with other settings are never used.

    ``work_dir`` holds the derived files (frames, reward cache) when the dataset directory is
    read-only (``srcp render --pixels-dir``). Corrupt episode files follow ``on_corrupt``
    (see :mod:`srcp_gym.datasets.exorl`): ``"warn"`` skips them with one warning that counts
    them, ``"raise"`` stops at the first.
    """
    from ..domains import get_domain_class

    get_domain_class(domain)
    if obs_type not in OBS_TYPES:
        raise ValueError(f"Unknown obs_type {obs_type!r}; valid values are {list(OBS_TYPES)}.")
    loc = locate(name_or_path, domain, root, work_dir)
    if not scan_buffer(loc.buffer):
        raise DatasetNotFoundError(not_found_message(loc, domain, os.fspath(name_or_path)))
    _check_collected_domain(loc, domain)
    common = dict(domain=domain, obs_type=obs_type, frame_stack=frame_stack, location=loc,
                  workers=workers, progress=progress)
    if obs_type == "states":
        buf = load_buffer(loc.buffer, ["observation", "action", "discount", "reward"],
                          on_corrupt=on_corrupt, required=("observation", "action"),
                          progress=progress, domain=domain, need_observation=True,
                          check=("physics",))  # relabelling sets these states
        record_domain(loc.derived, domain)
        a = buf.arrays
        return OfflineDataset(
            lengths=[f.length for f in buf.files], action=np.concatenate(a["action"]),
            discount=_cat_or_none(a, "discount", buf), reward=_cat_or_none(a, "reward", buf),
            observation=np.concatenate(a["observation"]), files=buf.files, **common)

    settings = normalize_settings(render_settings) if render_settings is not None else \
        default_settings(domain, image_size, camera_id, render_quality)
    if settings["domain"] != domain:
        raise DatasetMismatchError(f"Render settings are for {settings['domain']!r}, the "
                                   f"dataset is {domain!r}.")
    if render:
        render_frames(loc.buffer, loc.pixels, settings, workers=workers, on_corrupt=on_corrupt,
                      progress=progress)
    where = f" --pixels-dir {loc.work_dir}" if loc.work_dir is not None else ""
    hint = (f" `srcp render --domain {domain} --dataset {loc.directory} --image-size "
            f"{settings['image_size']} --camera-id {settings['camera_id']} --render-quality "
            f"{settings['render_quality']}{where}` (or load with render=True)")
    store = open_store(loc.pixels, settings, hint)
    wanted = [e["name"] for e in store.episodes]
    present = {p.name: p for p in scan_buffer(loc.buffer)}
    changed = [e["name"] for e in store.episodes
               if e["name"] not in present or present[e["name"]].stat().st_size != e["size"]]
    if changed:
        store.close()
        raise DatasetError(
            f"{len(changed)} episode file(s) changed or disappeared since the frames in "
            f"{store.directory} were rendered (first: {changed[0]}); render again:{hint}.")
    extra = len(present) - len(wanted)
    if extra > 0:
        warnings.warn(f"{extra} episode file(s) in {loc.buffer} have no rendered frames and are "
                      f"not used (corrupt, or added after rendering; to add them run{hint}).",
                      CorruptEpisodeWarning, stacklevel=2)
    buf = load_buffer(loc.buffer, ["action", "discount", "reward"], on_corrupt="raise",
                      progress=progress, only=set(wanted), domain=domain)
    record_domain(loc.derived, domain)
    if [f.name for f in buf.files] != wanted:
        store.close()
        raise DatasetError(f"The episodes of {loc.buffer} do not match the frame store "
                           f"{store.directory}; render again:{hint}.")
    a = buf.arrays
    return OfflineDataset(
        lengths=[f.length for f in buf.files], action=np.concatenate(a["action"]),
        discount=_cat_or_none(a, "discount", buf), reward=_cat_or_none(a, "reward", buf),
        frames=store, render_settings=settings, files=buf.files, **common)


def _check_collected_domain(loc: DatasetLocation, domain: str) -> None:
    """Datasets made by `srcp collect` record their domain: loading one for another is an error
    (an ExORL download carries no such record; widths are checked against the env instead)."""
    import json

    from .collect import MANIFEST

    try:
        recorded = json.loads((loc.directory / MANIFEST).read_text()).get("domain")
        source = MANIFEST
    except (OSError, ValueError, AttributeError):
        recorded, source = recorded_domain(loc.derived), DOMAIN_RECORD
    if recorded is not None and recorded != domain:
        raise DatasetMismatchError(
            f"{loc.directory} holds {recorded!r} data, not {domain!r} (see its {source}).")


def _cat_or_none(arrays: dict[str, list[np.ndarray | None]], key: str, buf) -> np.ndarray | None:
    """Concatenate one key; episodes without it get ExORL's defaults (reward 0, discount 1)."""
    parts = arrays.get(key, [])
    if not parts or all(p is None for p in parts):
        return None
    fill = 1.0 if key == "discount" else 0.0
    return np.concatenate([p if p is not None else np.full(f.n_steps, fill, np.float32)
                           for p, f in zip(parts, buf.files)])


__all__ = ["OfflineDataset", "StackedFrames", "load_dataset"]
