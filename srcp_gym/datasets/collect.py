"""Reward-free collection in ExORL's format, parallel and resumable.

Episode ``i`` is collected with its own seeds derived from ``(seed, i)``, so a collection gives
the same episodes whatever the number of workers, and an interrupted one, resumed, equals an
uninterrupted one. ``episodes`` is the number of episodes the buffer should hold: indices
already on disk are kept, missing ones are collected, numbering continues after the last. A
``collect.json`` beside the buffer records the options; resuming with different ones is an
error (use another dataset name instead).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import write_json_atomic
from ._pool import resolve_workers, run_jobs
from .agents import make_agent
from .errors import DatasetError
from .exorl import TASK_REWARD_PREFIX, parse_episode_file_name, scan_buffer, write_episode
from .paths import BUFFER_DIR, DatasetLocation, collection_directory

MANIFEST = "collect.json"


@dataclass
class CollectReport:
    buffer: Path
    written: list[Path] = field(default_factory=list)
    kept: int = 0

    @property
    def n_episodes(self) -> int:
        return self.kept + len(self.written)


def episode_seeds(seed: int, index: int) -> tuple[int, np.random.Generator]:
    """(env reset seed, agent Generator) of episode ``index``."""
    env_ss, agent_ss = np.random.SeedSequence(int(seed), spawn_key=(int(index),)).spawn(2)
    return int(env_ss.generate_state(1)[0]), np.random.default_rng(agent_ss)


class EpisodeRows:
    """Accumulates one episode as ExORL rows: row 0 is the reset (zero action, reward 0,
    discount 1); every step adds the state, the action, the reward, the discount (0 after a
    termination), the physics state and every task's reward. Shared by :func:`rollout` and
    the online recorder, so both write the same layout."""

    def __init__(self, obs: np.ndarray, info: Mapping[str, Any], action_dim: int):
        self.rows: dict[str, list] = {"observation": [obs],
                                      "action": [np.zeros(action_dim, np.float32)],
                                      "reward": [0.0], "discount": [1.0],
                                      "physics": [info["physics"]]}
        self.tasks = list(info["task_rewards"])
        self.task_rows = {t: [info["task_rewards"][t]] for t in self.tasks}

    def add(self, next_obs: np.ndarray, action: np.ndarray, reward: float, terminated: bool,
            info: Mapping[str, Any]) -> None:
        for key, value in (("observation", next_obs), ("action", action), ("reward", reward),
                           ("discount", 0.0 if terminated else 1.0),
                           ("physics", info["physics"])):
            self.rows[key].append(value)
        for t in self.tasks:
            self.task_rows[t].append(info["task_rewards"][t])

    def __len__(self) -> int:
        return len(self.rows["action"]) - 1

    def episode(self) -> dict[str, np.ndarray]:
        episode = {k: np.asarray(v) for k, v in self.rows.items()}
        episode.update({TASK_REWARD_PREFIX + t: np.asarray(v) for t, v in self.task_rows.items()})
        return episode


def rollout(env, agent, seed: int, index: int) -> dict[str, np.ndarray]:
    """One episode as ExORL rows: row 0 is the reset (zero action, reward 0, discount 1)."""
    env_seed, rng = episode_seeds(seed, index)
    obs, info = env.reset(seed=env_seed)
    agent.begin_episode(rng)
    rows = EpisodeRows(obs, info, env.action_space.shape[0])
    observe = getattr(agent, "observe", None)
    step, done = 0, False
    while not done:
        action = np.clip(np.asarray(agent.act(obs, step), np.float32), -1.0, 1.0)
        next_obs, reward, terminated, truncated, info = env.step(action)
        rows.add(next_obs, action, reward, terminated, info)
        if observe is not None:
            observe(obs, action, next_obs)
        obs, step, done = next_obs, step + 1, terminated or truncated
    return rows.episode()


_worker: dict[str, Any] = {}


def _init_collect_worker(config: dict[str, Any]) -> None:
    from ..env import SRCPEnv

    env = SRCPEnv(config["domain"], task=config["task"], obs_type="states",
                  max_episode_steps=config["max_episode_steps"])
    agent = make_agent(config["agent"], env.action_space.shape[0],
                       env.observation_space.shape[0], **config["agent_options"])
    _worker.clear()
    _worker.update(env=env, agent=agent, config=config)


def _collect_job(index: int) -> str:
    cfg = _worker["config"]
    episode = rollout(_worker["env"], _worker["agent"], cfg["seed"], index)
    return str(write_episode(cfg["buffer"], index, episode))


def existing_indices(buffer: Path) -> set[int]:
    out = set()
    for path in scan_buffer(buffer):
        parsed = parse_episode_file_name(path.name)
        if parsed is not None:
            out.add(parsed[0])
    return out


class MissingIndices:
    """The episode indices of ``range(n)`` not in ``have``, at most ``limit`` of them, in
    order and never materialised: ``--episodes 10000000000`` must not allocate up front."""

    def __init__(self, n: int, have: set[int], limit: int | None = None) -> None:
        self.n, self.have = n, have
        self.limit = None if limit is None else max(0, limit)

    def __len__(self) -> int:
        missing = self.n - sum(1 for i in self.have if 0 <= i < self.n)
        return missing if self.limit is None else min(missing, self.limit)

    def __contains__(self, i: object) -> bool:
        return isinstance(i, int) and 0 <= i < self.n and i not in self.have

    def __iter__(self):
        left = len(self)
        i = 0
        while left > 0:
            if i not in self.have:
                yield i
                left -= 1
            i += 1


def collect(domain: str, agent: str = "random", episodes: int = 10, *,
            out: str | os.PathLike | None = None, name: str | None = None,
            root: str | os.PathLike | None = None, workers: int | None = None, seed: int = 0,
            max_episode_steps: int | None = None, task: str | None = None,
            agent_options: Mapping[str, Any] | None = None, max_new: int | None = None,
            progress: bool = True) -> CollectReport:
    """Collect reward-free episodes into ``out`` (default ``<root>/<domain>/<name or agent>``).

    Every step stores the state observation, the action, the physics state and the reward of
    every task (``task_reward_<task>``); ``reward`` is the reward of ``task`` (default: the
    domain's first). ``max_new`` stops after that many new episodes (the rest is collected by
    a later call). ``workers=0`` collects in this process.
    """
    from ..domains import get_domain_class

    cls = get_domain_class(domain)
    _check_agent(agent, domain, agent_options)
    if int(episodes) != episodes or episodes < 0:
        raise ValueError(f"episodes must be a non-negative integer, got {episodes!r}.")
    if name is None:  # an empty --name is refused by the name rule, not replaced
        name = agent.replace(":", "_").replace(".", "_")
    directory = collection_directory(domain, name, out, root)
    loc = DatasetLocation(directory, directory / BUFFER_DIR, name)
    config = {"domain": domain, "agent": agent, "agent_options": dict(agent_options or {}),
              "seed": int(seed), "max_episode_steps": max_episode_steps,
              "task": task or cls.tasks[0]}
    _check_manifest(loc.directory / MANIFEST, config)
    loc.buffer.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(loc.buffer)
    have = existing_indices(loc.buffer)
    todo = MissingIndices(int(episodes), have, None if max_new is None else int(max_new))
    report = CollectReport(loc.buffer, kept=len(have))
    steps = cls.steps_per_episode() if max_episode_steps is None else max_episode_steps
    workers = resolve_workers(workers, len(todo) * steps, 5000)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        in_range = sum(1 for i in have if i < episodes)
        bar = tqdm(total=in_range + len(todo), initial=in_range, unit="episode",
                   desc="collecting")

    def record(index, path):
        report.written.append(Path(path))
        if bar is not None:
            bar.update(1)

    try:
        run_jobs(todo, _collect_job, workers, record, _init_collect_worker,
                 (dict(config, buffer=str(loc.buffer)),))
    finally:
        if bar is not None:
            bar.close()
        if workers == 0:
            env = _worker.pop("env", None)
            if env is not None:
                env.close()
            _worker.clear()
    report.written.sort(key=lambda p: parse_episode_file_name(p.name) or (0, 0))
    return report


def _check_agent(agent: str, domain: str, options: Mapping[str, Any] | None) -> None:
    """Build the agent once here, so a bad --agent or --agent-options fails before anything is
    written (and not inside a worker)."""
    from .domain_fit import domain_widths

    widths = domain_widths(domain)
    try:
        make_agent(agent, widths["action"], widths["observation"], **dict(options or {}))
    except (TypeError, AttributeError) as exc:
        raise ValueError(f"Agent {agent!r} cannot be built with options {dict(options or {})}: "
                         f"{exc}. An agent is a class taking (action_dim, obs_dim, **options) "
                         "with begin_episode(rng) and act(obs, step).") from exc


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_temporaries(buffer: Path) -> list[Path]:
    """Delete ``.<episode>.npz.<pid>.tmp`` files left by a killed writer (its pid is gone)."""
    removed = []
    for tmp in buffer.glob(".*.npz.*.tmp"):
        pid = tmp.name.rsplit(".", 2)[-2]
        if pid.isdigit() and not _pid_alive(int(pid)):
            tmp.unlink(missing_ok=True)
            removed.append(tmp)
    return removed


def _check_manifest(path: Path, config: dict[str, Any]) -> None:
    if path.exists():
        try:
            recorded = json.loads(path.read_text())
        except ValueError as exc:
            raise DatasetError(f"{path} is not valid JSON ({exc}); fix or delete it.") from exc
        diff = {k: (recorded.get(k), v) for k, v in config.items() if recorded.get(k) != v}
        if diff:
            detail = "; ".join(f"{k}: on disk {a!r}, now {b!r}" for k, (a, b) in diff.items())
            raise DatasetError(
                f"{path.parent} was collected with other options ({detail}). Resuming would mix "
                "two collections: pass the same options, or choose another --name / --out.")
        return
    write_json_atomic(path, config)
