"""APT (Liu & Abbeel, 2021) as URLB's ``icm_apt`` (``agent/icm_apt.py`` / ``icm_apt.yaml``, the
APT of URLB's and ExORL's tables): a representation trained with ICM's forward and inverse
losses, and the particle-based entropy reward (k = 12 nearest neighbours in the batch)."""

from __future__ import annotations

import torch as th
from torch import nn

from . import functional as fn
from .common import ExplorationAlgorithm, ExplorationSamples, ParticleReward, mlp, weight_init


class ICMRepresentation(nn.Module):
    """ICM with a Linear-LayerNorm-Tanh trunk whose output is APT's representation."""

    def __init__(self, obs_dim: int, action_dim: int, hidden_dim: int, rep_dim: int, lr: float,
                 knn_k: int, knn_avg: bool, knn_clip: float, knn_rms: bool):
        super().__init__()
        self.trunk = nn.Sequential(nn.Linear(obs_dim, rep_dim), nn.LayerNorm(rep_dim), nn.Tanh())
        self.forward_net = mlp(rep_dim + action_dim, hidden_dim, rep_dim, n_hidden=1)
        self.backward_net = nn.Sequential(mlp(2 * rep_dim, hidden_dim, action_dim, n_hidden=1),
                                          nn.Tanh())
        self.apply(weight_init)
        self.pbe = ParticleReward(knn_k, knn_avg, knn_clip, knn_rms)
        self.optimizer = th.optim.Adam(self.parameters(), lr=lr)

    def losses(self, obs: th.Tensor, action: th.Tensor, next_obs: th.Tensor
               ) -> tuple[th.Tensor, th.Tensor]:
        h, h_next = self.trunk(obs), self.trunk(next_obs)
        fwd = fn.forward_error(h_next, self.forward_net(th.cat([h, action], -1)))
        bwd = fn.forward_error(action, self.backward_net(th.cat([h, h_next], -1)))
        return fwd, bwd


class APT(ExplorationAlgorithm):
    """Active Pre-Training. URLB ``icm_apt.yaml``: ``icm_rep_dim`` 512, ``knn_k`` 12,
    ``knn_avg`` True, ``knn_rms`` False, ``knn_clip`` 0; the reward is on ``s_t``."""

    def __init__(self, policy="MlpPolicy", env=None, icm_rep_dim: int = 512, knn_k: int = 12,
                 knn_avg: bool = True, knn_rms: bool = False, knn_clip: float = 0.0,
                 **kwargs):
        self.icm_rep_dim, self.knn_k, self.knn_avg = int(icm_rep_dim), int(knn_k), bool(knn_avg)
        self.knn_rms, self.knn_clip = bool(knn_rms), float(knn_clip)
        super().__init__(policy, env, **kwargs)

    def _make_intrinsic(self, obs_dim: int, action_dim: int) -> nn.Module:
        return ICMRepresentation(obs_dim, action_dim, self.hidden_dim, self.icm_rep_dim,
                                 self.learning_rate, self.knn_k, self.knn_avg, self.knn_clip,
                                 self.knn_rms)

    def intrinsic_update(self, batch: ExplorationSamples) -> tuple[th.Tensor, dict[str, float]]:
        m = self.intrinsic
        fwd, bwd = m.losses(batch.observations, batch.actions, batch.next_observations)
        loss = self._step(m.optimizer, fwd.mean() + bwd.mean(), "ICM loss")
        with th.no_grad():
            reward = m.pbe(m.trunk(batch.observations))
        return reward, {"icm_loss": loss}
