"""Disagreement (Pathak et al., 2019) as URLB's ``agent/disagreement.py``: an ensemble of 5
forward models; the reward is the variance of their predictions."""

from __future__ import annotations

import torch as th
from torch import nn

from . import functional as fn
from .common import ExplorationAlgorithm, ExplorationSamples, mlp


class Ensemble(nn.Module):
    def __init__(self, obs_dim: int, action_dim: int, hidden_dim: int, n_models: int,
                 lr: float):
        super().__init__()
        # URLB keeps PyTorch's default initialisation for the ensemble (no weight_init).
        self.models = nn.ModuleList(mlp(obs_dim + action_dim, hidden_dim, obs_dim, n_hidden=1)
                                    for _ in range(n_models))
        self.optimizer = th.optim.Adam(self.parameters(), lr=lr)

    def forward(self, obs: th.Tensor, action: th.Tensor) -> th.Tensor:
        x = th.cat([obs, action], -1)
        return th.stack([model(x) for model in self.models])  # (M, B, D)


class Disagreement(ExplorationAlgorithm):
    """Self-supervised exploration via disagreement; ``n_models`` 5 (URLB's default)."""

    def __init__(self, policy="MlpPolicy", env=None, n_models: int = 5, **kwargs):
        self.n_models = int(n_models)
        super().__init__(policy, env, **kwargs)

    def _make_intrinsic(self, obs_dim: int, action_dim: int) -> nn.Module:
        return Ensemble(obs_dim, action_dim, self.hidden_dim, self.n_models, self.learning_rate)

    def intrinsic_update(self, batch: ExplorationSamples) -> tuple[th.Tensor, dict[str, float]]:
        m = self.intrinsic
        preds = m(batch.observations, batch.actions)
        errors = fn.forward_error(batch.next_observations.expand_as(preds), preds)
        loss = self._step(m.optimizer, errors.mean(), "disagreement loss")
        with th.no_grad():
            reward = fn.ensemble_disagreement(m(batch.observations, batch.actions))
        return reward, {"disagreement_loss": loss}
