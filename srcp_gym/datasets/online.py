"""Online collection support that needs no SB3: the episode recorder and the agent kind.

An online agent (one of URLB's exploration agents in ``srcp_sb3.exploration``, or any SB3
``OffPolicyAlgorithm`` named as ``package.module:Class``) learns while it collects; the
training loop is ``srcp_sb3.exploration.collect.collect_online``.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np

from .agents import AGENTS, import_agent
from .collect import EpisodeRows, episode_seeds
from .exorl import write_episode

#: ExORL's exploration datasets; kept equal to ``srcp_sb3.exploration.AGENT_NAMES`` (tested),
#: so the CLI can list them without importing torch.
ONLINE_AGENTS = ("rnd", "apt", "proto", "aps", "icm", "diayn", "smm", "disagreement")


def is_online_agent(spec: str) -> bool:
    """True for an agent trained online (``--steps``), False for a plain collection agent
    (``--episodes``); ``ValueError`` for an unknown one."""
    if spec in ONLINE_AGENTS:
        return True
    if spec in AGENTS:
        return False
    if ":" in spec:
        obj = import_agent(spec)
        try:
            from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
        except ImportError:
            return False
        return isinstance(obj, type) and issubclass(obj, OffPolicyAlgorithm)
    raise ValueError(f"Unknown agent {spec!r}; agents are {sorted(AGENTS)} (use --episodes), "
                     f"exploration agents {list(ONLINE_AGENTS)} (use --steps), or a class as "
                     "'package.module:ClassName'.")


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
