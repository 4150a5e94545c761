"""SMM (Lee et al., 2019) as URLB's ``agent/smm.py`` / ``smm.yaml``: a VAE density q(s | z) and a
skill predictor d(z | s) over one-hot skills (4), resampled at each episode start."""

from __future__ import annotations

import numpy as np
import torch as th
import torch.nn.functional as F
from torch import nn

from . import functional as fn
from .common import ExplorationAlgorithm, ExplorationSamples, mlp, weight_init
from .diayn import one_hot_skill


class VAE(nn.Module):
    """URLB's SMM VAE: 150-unit encoder/decoder, a 128-d code."""

    def __init__(self, in_dim: int, code_dim: int = 128, width: int = 150, beta: float = 0.5):
        super().__init__()
        self.beta, self.code_dim = float(beta), int(code_dim)
        self.enc = nn.Sequential(nn.Linear(in_dim, width), nn.ReLU(), nn.Linear(width, width),
                                 nn.ReLU())
        self.enc_mu = nn.Linear(width, code_dim)
        self.enc_logvar = nn.Linear(width, code_dim)
        self.dec = mlp(code_dim, width, in_dim)

    def loss(self, x: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """(beta * KL + mean squared error, per-sample summed squared error)."""
        h = self.enc(x)
        mu, logvar = self.enc_mu(h), self.enc_logvar(h)
        code = th.randn_like(mu) * (0.5 * logvar).exp() + mu
        sq_err = F.mse_loss(self.dec(code), x, reduction="none")
        kl = -0.5 * (1 + logvar - mu.square() - logvar.exp()).sum(1).mean()
        return self.beta * kl + sq_err.mean(), sq_err.sum(1, keepdim=True)


class SMMModule(nn.Module):
    def __init__(self, obs_dim: int, z_dim: int, hidden_dim: int, vae_beta: float,
                 sp_lr: float, vae_lr: float):
        super().__init__()
        self.z_pred_net = mlp(obs_dim, hidden_dim, z_dim)
        self.vae = VAE(obs_dim + z_dim, beta=vae_beta)
        self.apply(weight_init)
        self.pred_optimizer = th.optim.Adam(self.z_pred_net.parameters(), lr=sp_lr)
        self.vae_optimizer = th.optim.Adam(self.vae.parameters(), lr=vae_lr)


class SMM(ExplorationAlgorithm):
    """State Marginal Matching. URLB ``smm.yaml``: ``z_dim`` 4, ``sp_lr`` 1e-3, ``vae_lr`` 1e-2,
    ``vae_beta`` 0.5, entropy coefficients 1. Deviation: URLB's pretraining calls its
    fine-tuning skill schedule (``update_meta_ft``, a known slip); here a new skill is drawn at
    every episode start, as the paper and URLB's own comment say."""

    intrinsic_optimizers = ("pred_optimizer", "vae_optimizer")

    def __init__(self, policy="MlpPolicy", env=None, z_dim: int = 4, sp_lr: float = 1e-3,
                 vae_lr: float = 1e-2, vae_beta: float = 0.5, state_ent_coef: float = 1.0,
                 latent_ent_coef: float = 1.0, latent_cond_ent_coef: float = 1.0, **kwargs):
        self.z_dim = self.skill_dim = int(z_dim)
        self.sp_lr, self.vae_lr, self.vae_beta = float(sp_lr), float(vae_lr), float(vae_beta)
        self.state_ent_coef, self.latent_ent_coef = float(state_ent_coef), float(latent_ent_coef)
        self.latent_cond_ent_coef = float(latent_cond_ent_coef)
        super().__init__(policy, env, **kwargs)

    def sample_skill(self) -> np.ndarray:
        return one_hot_skill(self._skill_rng, self.z_dim)

    def _make_intrinsic(self, obs_dim: int, action_dim: int) -> nn.Module:
        return SMMModule(obs_dim, self.z_dim, self.hidden_dim, self.vae_beta, self.sp_lr,
                         self.vae_lr)

    def intrinsic_update(self, batch: ExplorationSamples) -> tuple[th.Tensor, dict[str, float]]:
        m, obs, z = self.intrinsic, batch.observations, batch.skills
        vae_loss, h_s_z = m.vae.loss(th.cat([obs, z], 1))
        vae_value = self._step(m.vae_optimizer, vae_loss, "SMM VAE loss")
        h_z_s = F.cross_entropy(m.z_pred_net(obs), z.argmax(1), reduction="none")[:, None]
        pred_value = self._step(m.pred_optimizer, h_z_s.mean(), "SMM predictor loss")
        reward = fn.smm_reward(h_s_z.detach(), h_z_s.detach(), self.z_dim, self.state_ent_coef,
                               self.latent_ent_coef, self.latent_cond_ent_coef)
        return reward, {"vae_loss": vae_value, "pred_loss": pred_value}
