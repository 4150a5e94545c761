"""DIAYN (Eysenbach et al., 2019) as URLB's ``agent/diayn.py`` / ``diayn.yaml``: one-hot skills
(16, resampled every 50 steps and at each episode start) and a discriminator q(z | s')."""

from __future__ import annotations

import numpy as np
import torch as th
import torch.nn.functional as F
from torch import nn

from . import functional as fn
from .common import ExplorationAlgorithm, ExplorationSamples, mlp, weight_init


class Discriminator(nn.Module):
    def __init__(self, obs_dim: int, skill_dim: int, hidden_dim: int, lr: float):
        super().__init__()
        self.net = mlp(obs_dim, hidden_dim, skill_dim)
        self.apply(weight_init)
        self.optimizer = th.optim.Adam(self.net.parameters(), lr=lr)


def one_hot_skill(rng: np.random.Generator, dim: int) -> np.ndarray:
    skill = np.zeros(dim, np.float32)
    skill[rng.integers(dim)] = 1.0
    return skill


class DIAYN(ExplorationAlgorithm):
    """Diversity is all you need. URLB ``diayn.yaml``: ``skill_dim`` 16,
    ``update_skill_every_step`` 50, ``diayn_scale`` 1."""

    def __init__(self, policy="MlpPolicy", env=None, skill_dim: int = 16,
                 update_skill_every_step: int = 50, diayn_scale: float = 1.0, **kwargs):
        self.skill_dim = int(skill_dim)
        self.update_skill_every_step = self.skill_every = int(update_skill_every_step)
        self.diayn_scale = float(diayn_scale)
        super().__init__(policy, env, **kwargs)

    def sample_skill(self) -> np.ndarray:
        return one_hot_skill(self._skill_rng, self.skill_dim)

    def _make_intrinsic(self, obs_dim: int, action_dim: int) -> nn.Module:
        return Discriminator(obs_dim, self.skill_dim, self.hidden_dim, self.learning_rate)

    def intrinsic_update(self, batch: ExplorationSamples) -> tuple[th.Tensor, dict[str, float]]:
        m, skill, next_obs = self.intrinsic, batch.skills, batch.next_observations
        loss = F.cross_entropy(m.net(next_obs), skill.argmax(1))
        loss_value = self._step(m.optimizer, loss, "DIAYN loss")
        with th.no_grad():
            reward = fn.diayn_reward(m.net(next_obs), skill) * self.diayn_scale
        return reward, {"diayn_loss": loss_value}
