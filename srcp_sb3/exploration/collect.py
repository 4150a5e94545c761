"""``srcp collect --agent rnd --steps N``: train an exploration agent online, reward-free, and
write every episode it experiences in ExORL format.

Resuming: the agent, its replay buffer and every RNG are checkpointed at episode boundaries
(every ``checkpoint_every`` steps and at the end) under ``<dataset>/checkpoint/``. The replay
buffer is checkpointed incrementally (:mod:`.replay_checkpoint`): each checkpoint adds only
the rows of its new episodes that their ExORL files do not hold. A rerun restores the newest
checkpoint, deletes the episodes written after it (index >= the checkpoint's next episode)
and collects them again, so an interrupted and resumed collection writes the same episodes
as an uninterrupted one. ``steps`` is rounded up to whole episodes.
"""

from __future__ import annotations

import inspect
import json
import math
import os
import pickle
import random
import shutil
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import TrainFrequencyUnit
from stable_baselines3.common.vec_env import DummyVecEnv

from srcp_gym.atomic import atomic_path, write_json_atomic
from srcp_gym.datasets.agents import resolve_agent
from srcp_gym.datasets.collect import (
    MANIFEST,
    CollectReport,
    _check_manifest,
    existing_indices,
    remove_stale_temporaries,
)
from srcp_gym.datasets.errors import DatasetError
from srcp_gym.datasets.exorl import parse_episode_file_name, scan_buffer
from srcp_gym.datasets.online import EpisodeRecorder
from srcp_gym.datasets.paths import BUFFER_DIR, collection_directory

from . import AGENT_NAMES, get_agent
from . import replay_checkpoint as replay

CHECKPOINT_DIR = "checkpoint"
POINTER = "latest.json"


def resolve_online_agent(spec: str) -> type[OffPolicyAlgorithm]:
    """An exploration agent's class by name, or an ``OffPolicyAlgorithm`` subclass named as
    ``package.module:Class``."""
    if spec in AGENT_NAMES:
        return get_agent(spec)
    if ":" not in spec:
        raise DatasetError(f"Unknown online agent {spec!r}; choices are {list(AGENT_NAMES)} or "
                           "an SB3 OffPolicyAlgorithm class as 'package.module:Class'.")
    cls = resolve_agent(spec)
    if not (isinstance(cls, type) and issubclass(cls, OffPolicyAlgorithm)):
        raise DatasetError(f"{spec!r} is not an SB3 OffPolicyAlgorithm subclass, so it cannot "
                           "learn online: collect with --episodes instead.")
    return cls


def accepted_options(cls: type) -> list[str]:
    """Keyword options the class's constructors accept (all along its MRO while they pass
    ``**kwargs`` up)."""
    names: list[str] = []
    for klass in cls.__mro__:
        if "__init__" not in vars(klass):
            continue
        params = inspect.signature(klass.__init__).parameters
        names += [n for n, p in params.items() if n not in ("self", "policy", "env")
                  and not n.startswith("_") and p.kind is not p.VAR_KEYWORD and n not in names]
        if not any(p.kind is p.VAR_KEYWORD for p in params.values()):
            break
    return names


def build_agent(cls: type, env, seed: int, options: Mapping[str, Any]) -> OffPolicyAlgorithm:
    try:
        return cls("MlpPolicy", env, seed=int(seed), **dict(options))
    except TypeError as exc:
        raise DatasetError(f"Agent {cls.__name__} cannot be built with options {dict(options)} "
                           f"({exc}); it accepts {accepted_options(cls)}.") from exc


def agent_settings(model: OffPolicyAlgorithm, options: Mapping[str, Any]) -> dict[str, Any]:
    """Every setting of the agent, JSON-normalised (so it compares equal to collect.json)."""
    settings = model.settings() if hasattr(model, "settings") else dict(options)
    return json.loads(json.dumps(settings, default=str))


def rng_state(model: OffPolicyAlgorithm) -> dict[str, Any]:
    """Every RNG a rollout or an update draws from: torch, NumPy's and Python's global ones,
    the warm-up action space's and, for skill methods, the skill Generator."""
    state = {"torch": th.get_rng_state(), "numpy": np.random.get_state(),
             "random": random.getstate(),
             "action_space": model.action_space.np_random.bit_generator.state}
    if getattr(model, "_skill_rng", None) is not None:
        state["skill"] = model._skill_rng.bit_generator.state
    return state


def set_rng_state(model: OffPolicyAlgorithm, state: Mapping[str, Any]) -> None:
    th.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["random"])
    model.action_space.np_random.bit_generator.state = state["action_space"]
    if "skill" in state:
        model._skill_rng.bit_generator.state = state["skill"]


def save_checkpoint(model: OffPolicyAlgorithm, directory: Path, next_episode: int,
                    buffer_dir: Path, previous: dict[str, Any] | None = None) -> dict[str, Any]:
    """Model, RNG states and the replay buffer's state in a new step folder, plus a segment
    with the buffer rows since ``previous`` (the last checkpoint's pointer) that the episode
    files in ``buffer_dir`` do not hold, each written atomically; then the pointer (atomic
    too) and what it no longer names are removed, so a kill at any moment leaves a complete
    checkpoint. Returns the new pointer."""
    step = int(model.num_timesteps)
    step_dir = directory / f"step_{step:012d}"
    with atomic_path(step_dir / "model.zip", keep_suffix=True) as tmp:
        model.save(tmp)
    buffer = model.replay_buffer
    replay.save_state(buffer, step_dir / replay.STATE_FILE)
    start, first, segments = 0, 0, []  # no previous segments: derive from every episode
    if previous is not None and "replay" in previous:
        start, first = previous["num_timesteps"], previous["next_episode"]
        segments = previous["replay"]
    if step > start:
        segments = [*segments, replay.save_segment(buffer, directory, buffer_dir, start, step,
                                                   (first, next_episode))]
    segments = replay.live_segments(segments, step, buffer.buffer_size)
    with atomic_path(step_dir / "rng.pkl") as tmp, open(tmp, "wb") as f:
        pickle.dump(rng_state(model), f)
    pointer = {"num_timesteps": step, "next_episode": int(next_episode),
               "path": step_dir.name, "replay": segments}
    write_json_atomic(directory / POINTER, pointer, fsync=True)
    for old in directory.glob("step_*"):
        if old != step_dir:
            shutil.rmtree(old, ignore_errors=True)
    replay.remove_other_segments(directory, segments)
    return pointer


def load_checkpoint_buffer(model: OffPolicyAlgorithm, checkpoint: dict[str, Any],
                           directory: Path, buffer_dir: Path) -> None:
    """Restore the replay buffer of ``checkpoint`` (whole-buffer pickles of older srcp too)."""
    if "replay" not in checkpoint:
        model.load_replay_buffer(checkpoint["dir"] / "replay_buffer.pkl")
        return
    model.replay_buffer = replay.load_buffer(directory, checkpoint["dir"] / replay.STATE_FILE,
                                             buffer_dir, checkpoint["replay"],
                                             checkpoint["num_timesteps"])
    model.replay_buffer.device = model.device


def read_checkpoint(directory: Path) -> dict[str, Any] | None:
    pointer = directory / POINTER
    if not pointer.exists():
        return None
    try:
        data = json.loads(pointer.read_text())
    except ValueError as exc:
        raise DatasetError(f"{pointer} is not valid JSON ({exc}); delete the checkpoint folder "
                           "and the episodes to start again.") from exc
    data["dir"] = directory / data["path"]
    return data


def _delete_episodes_from(buffer: Path, first: int) -> int:
    removed = 0
    for path in scan_buffer(buffer):
        parsed = parse_episode_file_name(path.name)
        if parsed is not None and parsed[0] >= first:
            path.unlink()
            removed += 1
    return removed


class _Progress(BaseCallback):
    """tqdm bar over env steps (its rate is steps/s) with episodes and the intrinsic reward."""

    def __init__(self, total: int, initial: int, recorder: EpisodeRecorder):
        super().__init__()
        from tqdm.auto import tqdm

        self.recorder = recorder
        self.bar = tqdm(total=total, initial=initial, unit="step", desc="collecting",
                        dynamic_ncols=True)

    def _on_step(self) -> bool:
        self.bar.update(1)
        if self.recorder.at_episode_start or self.n_calls % 100 == 0:
            logs = getattr(self.model, "last_logs", {}) or {}
            postfix = {"episodes": self.recorder.index}
            if "intrinsic_reward" in logs:
                postfix["intr"] = f"{logs['intrinsic_reward']:.3g}"
            self.bar.set_postfix(postfix, refresh=False)
        return True

    def close(self) -> None:
        self.bar.close()


def _aligned(model: OffPolicyAlgorithm, steps: int, episode_steps: int) -> bool:
    """Whether ``learn()`` can stop exactly after ``steps`` (a whole number of rollouts)."""
    freq = model.train_freq
    if freq.unit == TrainFrequencyUnit.EPISODE:
        return (steps // episode_steps) % freq.frequency == 0
    return steps % freq.frequency == 0


def collect_online(domain: str, agent: str = "rnd", steps: int = 1_000_000, *,
                   out: str | os.PathLike | None = None, name: str | None = None,
                   root: str | os.PathLike | None = None, seed: int = 0,
                   max_episode_steps: int | None = None, task: str | None = None,
                   agent_options: Mapping[str, Any] | None = None,
                   checkpoint_every: int = 100_000, progress: bool = True,
                   callback: BaseCallback | None = None) -> CollectReport:
    """Train ``agent`` online for ``steps`` env steps (rounded up to whole episodes) on
    ``SRCPEnv(domain, obs_type="states")`` and write every episode into ``out``'s buffer.
    ``callback`` is an extra SB3 callback (e.g. to stop early)."""
    from srcp_gym.domains import get_domain_class
    from srcp_gym.env import SRCPEnv

    if int(steps) != steps or steps < 1:
        raise DatasetError(f"steps must be a positive integer, got {steps!r}.")
    if int(checkpoint_every) != checkpoint_every or checkpoint_every < 1:
        raise DatasetError(f"checkpoint_every must be a positive integer, got "
                           f"{checkpoint_every!r}.")
    cls_domain = get_domain_class(domain)
    cls = resolve_online_agent(agent)
    options = dict(agent_options or {})
    if name is None:  # an empty --name is refused by the name rule, not replaced
        name = agent.replace(":", "_").replace(".", "_")
    directory = collection_directory(domain, name, out, root)
    buffer, ckpt_dir = directory / BUFFER_DIR, directory / CHECKPOINT_DIR
    task = task or cls_domain.tasks[0]

    report = CollectReport(buffer)
    env = SRCPEnv(domain, task=task, obs_type="states", max_episode_steps=max_episode_steps)
    recorder = EpisodeRecorder(env, buffer, seed, on_episode=report.written.append)
    venv = DummyVecEnv([lambda: recorder])
    model = build_agent(cls, venv, seed, options)
    config = {"domain": domain, "agent": agent, "mode": "online", "agent_options": options,
              "agent_settings": agent_settings(model, options), "seed": int(seed),
              "max_episode_steps": max_episode_steps, "task": task}
    _check_manifest(directory / MANIFEST, config)
    buffer.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(buffer)

    checkpoint = read_checkpoint(ckpt_dir)
    recorder.index = checkpoint["next_episode"] if checkpoint else 0
    removed = _delete_episodes_from(buffer, recorder.index)
    if removed:
        print(f"{buffer}: removed {removed} episode(s) written after the last checkpoint; "
              "collecting them again.", file=sys.stderr)
    report.kept = len(existing_indices(buffer))
    if checkpoint:
        model = cls.load(checkpoint["dir"] / "model.zip", env=venv, device=model.device)
        load_checkpoint_buffer(model, checkpoint, ckpt_dir, buffer)
        with open(checkpoint["dir"] / "rng.pkl", "rb") as f:
            set_rng_state(model, pickle.load(f))
        model._last_obs = None  # learn() resets the env: the next episode's seeded reset

    episode_steps = env.max_episode_steps
    target = math.ceil(int(steps) / episode_steps) * episode_steps
    progress_cb = _Progress(target, model.num_timesteps, recorder) if progress else None
    callbacks = [c for c in (progress_cb, callback) if c is not None]
    last_checkpoint = model.num_timesteps
    try:
        while model.num_timesteps < target:
            # Stop learn() at an episode boundary that ends a rollout, so the checkpoint holds
            # every stored transition and no update is pending.
            stop = max(last_checkpoint + int(checkpoint_every), model.num_timesteps + 1)
            stop = math.ceil(stop / episode_steps) * episode_steps
            while stop < target and not _aligned(model, stop, episode_steps):
                stop += episode_steps
            stop = min(stop, target)
            model.learn(stop - model.num_timesteps, callback=CallbackList(list(callbacks)),
                        reset_num_timesteps=False, log_interval=None)
            if recorder.at_episode_start and model.num_timesteps == stop:
                checkpoint = save_checkpoint(model, ckpt_dir, recorder.index, buffer, checkpoint)
                last_checkpoint = model.num_timesteps
    finally:
        if progress_cb is not None:
            progress_cb.close()
        env.close()
    report.written.sort(key=lambda p: parse_episode_file_name(p.name) or (0, 0))
    return report
