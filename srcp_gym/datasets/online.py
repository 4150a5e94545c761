"""Online collection support that needs no SB3: the episode recorder and the agent kind.

An online agent (one of URLB's exploration agents, or any SB3 ``OffPolicyAlgorithm`` named as
``package.module:Class``) learns while it collects. srcp_gym finds the code that trains it
through the entry point group ``srcp_gym.online_collectors`` (srcp_sb3 declares its
``srcp_sb3.exploration``), so it never imports srcp_sb3. A provider is any object with
``AGENT_NAMES`` (the agents it trains) and ``collect_online(domain, agent, steps, **options)``
returning a :class:`~srcp_gym.datasets.collect.CollectReport`.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from .agents import AGENTS, import_agent
from .collect import EpisodeRows, episode_seeds
from .errors import DatasetError
from .exorl import write_episode

ENTRY_POINT_GROUP = "srcp_gym.online_collectors"
NO_PROVIDER = ("online agents need the srcp_sb3 package (installed with srcp: pip install "
               "srcp), and no online collector is installed")


@functools.cache
def online_collectors() -> dict[str, Any]:
    """The installed online collectors by entry-point name (loaded once: importing one may
    import torch)."""
    providers = {}
    for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda ep: ep.name):
        try:
            providers[ep.name] = ep.load()
        except Exception as exc:  # noqa: BLE001 - a broken provider must not hide the others
            raise DatasetError(f"The online collector {ep.name!r} ({ep.value}) failed to load: "
                               f"{type(exc).__name__}: {exc}") from exc
    return providers


def online_agents() -> tuple[str, ...]:
    """Names of the agents the installed collectors train online (srcp_sb3: ExORL's
    exploration datasets)."""
    return tuple(name for p in online_collectors().values() for name in p.AGENT_NAMES)


def online_collector(spec: str) -> Callable[..., Any]:
    """The ``collect_online`` that trains ``spec`` (a name, or a class for the first
    provider); a ``DatasetError`` naming srcp_sb3 when none is installed."""
    providers = online_collectors()
    for provider in providers.values():
        if spec in provider.AGENT_NAMES:
            return provider.collect_online
    if ":" in spec and providers:
        return next(iter(providers.values())).collect_online
    raise DatasetError(f"--agent {spec}: {NO_PROVIDER}." if not providers else
                       f"No installed online collector trains {spec!r}; they train "
                       f"{list(online_agents())}.")


def is_online_agent(spec: str) -> bool:
    """True for an agent trained online (``--steps``), False for a plain collection agent
    (``--episodes``); ``ValueError`` for an unknown one."""
    if spec in AGENTS:
        return False
    if ":" in spec:
        obj = import_agent(spec)
        try:
            from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
        except ImportError:
            return False
        return isinstance(obj, type) and issubclass(obj, OffPolicyAlgorithm)
    names = online_agents()
    if spec in names:
        return True
    online = f"exploration agents {list(names)} (use --steps)" if names else NO_PROVIDER
    raise ValueError(f"Unknown agent {spec!r}; agents are {sorted(AGENTS)} (use --episodes), "
                     f"a class as 'package.module:ClassName', or {online}.")


class EpisodeRecorder(gym.Wrapper):
    """Writes every episode the wrapped env runs to ``buffer`` in ExORL format (the rows of
    :class:`~srcp_gym.datasets.collect.EpisodeRows`, as ``srcp collect`` writes them).

    Episode ``index`` is reset with the same seed as in a non-learning collection (ignoring the
    seed the caller passes), so a resumed run replays the same resets. The learner sees reward
    0: collection is reward-free; the stored ``reward`` and ``task_reward_*`` are the env's.
    """

    def __init__(self, env: gym.Env, buffer: str | os.PathLike, seed: int, next_index: int = 0,
                 on_episode: Callable[[Path], None] | None = None):
        super().__init__(env)
        self.buffer, self.seed, self.index = Path(buffer), int(seed), int(next_index)
        self.on_episode = on_episode
        self._rows: EpisodeRows | None = None

    @property
    def at_episode_start(self) -> bool:
        """No step taken since the last reset (or never reset)."""
        return self._rows is None or len(self._rows) == 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=episode_seeds(self.seed, self.index)[0], options=options)
        self._rows = EpisodeRows(obs, info, self.env.action_space.shape[0])
        return obs, info

    def step(self, action):
        if self._rows is None:
            raise gym.error.ResetNeeded("Call reset() before step().")
        action = np.clip(np.asarray(action, np.float32).reshape(-1), -1.0, 1.0)
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._rows.add(obs, action, reward, terminated, info)
        if terminated or truncated:
            path = write_episode(self.buffer, self.index, self._rows.episode())
            self.index += 1
            self._rows = None
            if self.on_episode is not None:
                self.on_episode(Path(path))
        return obs, 0.0, terminated, truncated, info
