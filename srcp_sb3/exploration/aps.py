"""APS (Liu & Abbeel, 2021) as URLB's ``agent/aps.py`` / ``aps.yaml``: successor features with a
unit task vector w as the skill (resampled every 5 steps and at each episode start), reward =
particle entropy of phi(s') + w . phi(s') / ||phi(s')||, and a successor-feature critic."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from torch import nn

from . import functional as fn
from .common import ExplorationAlgorithm, ExplorationSamples, ParticleReward, mlp, weight_init


class APSModule(nn.Module):
    def __init__(self, obs_dim: int, sf_dim: int, hidden_dim: int, lr: float, knn_k: int,
                 knn_avg: bool, knn_clip: float, knn_rms: bool):
        super().__init__()
        self.state_feat_net = mlp(obs_dim, hidden_dim, sf_dim)
        self.apply(weight_init)
        self.pbe = ParticleReward(knn_k, knn_avg, knn_clip, knn_rms)
        self.optimizer = th.optim.Adam(self.state_feat_net.parameters(), lr=lr)


class APS(ExplorationAlgorithm):
    """Active Pretraining with Successor features. URLB ``aps.yaml``: ``sf_dim`` 10,
    ``update_task_every_step`` 5, ``knn_k`` 12, ``knn_avg`` True, ``knn_rms`` True,
    ``knn_clip`` 1e-4. (``num_init_steps`` and ``lstsq_batch_size`` are fine-tuning settings
    and are not part of reward-free collection.)"""

    def __init__(self, policy="MlpPolicy", env=None, sf_dim: int = 10,
                 update_task_every_step: int = 5, knn_k: int = 12, knn_avg: bool = True,
                 knn_rms: bool = True, knn_clip: float = 1e-4, **kwargs):
        self.sf_dim = self.skill_dim = int(sf_dim)
        self.update_task_every_step = self.skill_every = int(update_task_every_step)
        self.knn_k, self.knn_avg, self.knn_rms = int(knn_k), bool(knn_avg), bool(knn_rms)
        self.knn_clip = float(knn_clip)
        super().__init__(policy, env, **kwargs)

    def _policy_extra_kwargs(self) -> dict[str, Any]:
        return {"sf_dim": self.sf_dim}

    def sample_skill(self) -> np.ndarray:
        w = self._skill_rng.standard_normal(self.sf_dim)
        return (w / np.linalg.norm(w)).astype(np.float32)

    def _make_intrinsic(self, obs_dim: int, action_dim: int) -> nn.Module:
        return APSModule(obs_dim, self.sf_dim, self.hidden_dim, self.learning_rate, self.knn_k,
                         self.knn_avg, self.knn_clip, self.knn_rms)

    def intrinsic_update(self, batch: ExplorationSamples) -> tuple[th.Tensor, dict[str, float]]:
        m, task, next_obs = self.intrinsic, batch.skills, batch.next_observations
        loss = self._step(m.optimizer, fn.aps_loss(m.state_feat_net(next_obs), task), "APS loss")
        with th.no_grad():
            rep = m.state_feat_net(next_obs)
            entropy, sf = m.pbe(rep), fn.sf_reward(rep, task)
        return entropy + sf, {"aps_loss": loss, "entropy_reward": float(entropy.mean()),
                              "sf_reward": float(sf.mean())}
