"""RND (Burda et al., 2019) as in URLB's ``agent/rnd.py`` / ``rnd.yaml``: a predictor regresses a
frozen random network on batch-normalised states; the reward is its error over the running
std of errors."""

from __future__ import annotations

import torch as th
from torch import nn

from . import functional as fn
from .common import ExplorationAlgorithm, ExplorationSamples, RunningMeanStd, mlp, weight_init


class RNDModule(nn.Module):
    def __init__(self, obs_dim: int, hidden_dim: int, rep_dim: int, lr: float,
                 clip: float = 5.0):
        super().__init__()
        self.clip = float(clip)
        self.normalize = nn.BatchNorm1d(obs_dim, affine=False)
        self.predictor = mlp(obs_dim, hidden_dim, rep_dim)
        self.target = mlp(obs_dim, hidden_dim, rep_dim)
        self.apply(weight_init)
        self.target.requires_grad_(False)
        self.error_rms = RunningMeanStd((1,))
        self.optimizer = th.optim.Adam(self.predictor.parameters(), lr=lr)

    def forward(self, obs: th.Tensor) -> th.Tensor:
        x = self.normalize(obs).clamp(-self.clip, self.clip)
        return fn.rnd_error(self.predictor(x), self.target(x))


class RND(ExplorationAlgorithm):
    """Random Network Distillation. ``rnd_rep_dim`` 512, ``rnd_scale`` 1 (URLB ``rnd.yaml``);
    the reward is computed on the batch's states ``s_t``."""

    def __init__(self, policy="MlpPolicy", env=None, rnd_rep_dim: int = 512,
                 rnd_scale: float = 1.0, rnd_clip: float = 5.0, **kwargs):
        self.rnd_rep_dim, self.rnd_scale, self.rnd_clip = int(rnd_rep_dim), float(rnd_scale), \
            float(rnd_clip)
        super().__init__(policy, env, **kwargs)

    def _make_intrinsic(self, obs_dim: int, action_dim: int) -> nn.Module:
        return RNDModule(obs_dim, self.hidden_dim, self.rnd_rep_dim, self.learning_rate,
                         self.rnd_clip)

    def intrinsic_update(self, batch: ExplorationSamples) -> tuple[th.Tensor, dict[str, float]]:
        m = self.intrinsic
        loss = self._step(m.optimizer, m(batch.observations).mean(), "RND loss")
        with th.no_grad():  # URLB recomputes the error after the update (BN in train mode)
            error = m(batch.observations)
            _, var = m.error_rms.update(error)
            reward = fn.rnd_reward(error, var, self.rnd_scale)
        return reward, {"rnd_loss": loss}
