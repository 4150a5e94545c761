"""ICM (Pathak et al., 2017) as URLB's ``agent/icm.py`` / ``icm.yaml``: forward and inverse
models on raw states; the reward is ``log(1 + icm_scale * forward error)``."""

from __future__ import annotations

import torch as th
from torch import nn

from . import functional as fn
from .common import ExplorationAlgorithm, ExplorationSamples, mlp, weight_init


class ICMModule(nn.Module):
    def __init__(self, obs_dim: int, action_dim: int, hidden_dim: int, lr: float):
        super().__init__()
        self.forward_net = mlp(obs_dim + action_dim, hidden_dim, obs_dim, n_hidden=1)
        self.backward_net = nn.Sequential(mlp(2 * obs_dim, hidden_dim, action_dim, n_hidden=1),
                                          nn.Tanh())
        self.apply(weight_init)
        self.optimizer = th.optim.Adam(self.parameters(), lr=lr)

    def forward(self, obs: th.Tensor, action: th.Tensor, next_obs: th.Tensor
                ) -> tuple[th.Tensor, th.Tensor]:
        fwd = fn.forward_error(next_obs, self.forward_net(th.cat([obs, action], -1)))
        bwd = fn.forward_error(action, self.backward_net(th.cat([obs, next_obs], -1)))
        return fwd, bwd


class ICM(ExplorationAlgorithm):
    """Intrinsic Curiosity Module. ``icm_scale`` 1 (URLB ``icm.yaml``)."""

    def __init__(self, policy="MlpPolicy", env=None, icm_scale: float = 1.0, **kwargs):
        self.icm_scale = float(icm_scale)
        super().__init__(policy, env, **kwargs)

    def _make_intrinsic(self, obs_dim: int, action_dim: int) -> nn.Module:
        return ICMModule(obs_dim, action_dim, self.hidden_dim, self.learning_rate)

    def intrinsic_update(self, batch: ExplorationSamples) -> tuple[th.Tensor, dict[str, float]]:
        m = self.intrinsic
        fwd, bwd = m(batch.observations, batch.actions, batch.next_observations)
        loss = self._step(m.optimizer, fwd.mean() + bwd.mean(), "ICM loss")
        with th.no_grad():
            fwd, _ = m(batch.observations, batch.actions, batch.next_observations)
            reward = fn.icm_reward(fwd, self.icm_scale)
        return reward, {"icm_loss": loss}
