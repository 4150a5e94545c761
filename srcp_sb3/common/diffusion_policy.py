"""Skill-conditioned diffusion policy: the consistency policy's network and noise levels as
an EDM denoiser (Karras et al. 2022), sampled with k Euler steps of the probability-flow ODE.

D(x; σ) = c_skip(σ)·x + c_out(σ)·F(c_in(σ)·x, t(σ), s, z) with c_skip = σ_d²/(σ² + σ_d²) and
c_out = σ·σ_d/√(σ² + σ_d²); trained by ``λ(σ)·‖D(a + σε; σ) − a‖²``, λ = (σ² + σ_d²)/(σ·σ_d)²,
σ drawn from the N training levels. Sampling: x_0 = σ_max·ε, then k levels of the Karras
schedule from σ_max down, ``x ← D + (σ_next/σ)·(x − D)`` with σ_next = 0 after the last
(k denoiser calls; classifier-free guidance mixes D of z and ∅ as the consistency actor).
"""

from __future__ import annotations

import torch
from torch import Tensor

from srcp_sb3.common.consistency_policy import (
    CFG_OMEGA,
    Conditioning,
    ConsistencyPolicy,
    karras_sigmas,
)
from srcp_sb3.common.torch_utils import randint, randn


def edm_scalings(sigma: Tensor, sigma_data: float = 0.5) -> tuple[Tensor, Tensor, Tensor]:
    """EDM preconditioning (c_skip, c_out, c_in): D is the identity as σ → 0."""
    c_skip = sigma_data**2 / (sigma**2 + sigma_data**2)
    c_out = sigma * sigma_data / (sigma**2 + sigma_data**2).sqrt()
    c_in = 1 / (sigma**2 + sigma_data**2).sqrt()
    return c_skip, c_out, c_in


def edm_weight(sigma: Tensor, sigma_data: float = 0.5) -> Tensor:
    """EDM loss weight ``λ(σ) = (σ² + σ_d²)/(σ·σ_d)²`` (unit effective weight per level)."""
    return (sigma**2 + sigma_data**2) / (sigma * sigma_data) ** 2


def euler_step(x: Tensor, denoised: Tensor, sigma: Tensor, sigma_next: Tensor) -> Tensor:
    """One Euler step of dx/dσ = (x − D)/σ from σ to σ_next."""
    return denoised + (sigma_next / sigma) * (x - denoised)


class DiffusionPolicy(ConsistencyPolicy):
    """The :class:`ConsistencyPolicy` network as a diffusion denoiser (see the module)."""

    def scalings(self, sigma: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        return edm_scalings(sigma, self.sigma_data)

    def sampling_sigmas(self, n_steps: int = 1, device: torch.device | None = None,
                        dtype: torch.dtype = torch.float32) -> Tensor:
        """The ``n_steps`` levels the sampler visits: a Karras schedule of that length."""
        if n_steps < 1:
            raise ValueError(f"diffusion_steps must be at least 1, got {n_steps}")
        return karras_sigmas(n_steps, self.sigma_min, self.sigma_max, self.rho, device, dtype)

    def sample(self, obs: Tensor, z: Tensor, omega: float = CFG_OMEGA,
               generator: torch.Generator | None = None, n_steps: int = 1,
               mix: str = "raw",
               cond: Conditioning | None = None,
               null_cond: Conditioning | None = None) -> Tensor:
        """Action in [−1, 1] after ``n_steps`` guided denoiser calls; differentiable."""
        shape = (obs.shape[0], self.action_dim)
        dev, dt = obs.device, obs.dtype
        sigmas = self.sampling_sigmas(n_steps, dev, dt)
        x = self.sigma_max * randn(shape, device=dev, dtype=dt, generator=generator)
        for k in range(n_steps):
            d = self.guided_denoise(x, sigmas[k], obs, z, omega, mix, cond, null_cond)
            x = d if k == n_steps - 1 else euler_step(x, d, sigmas[k], sigmas[k + 1])
        return x

    def bc_loss_per_sample(self, actions: Tensor, obs: Tensor, z: Tensor,
                           generator: torch.Generator | None = None,
                           cond: Conditioning | None = None) -> Tensor:
        """The denoising loss ``λ(σ)·mean_A((D(a + σε; σ) − a)²)`` per sample, (B,)."""
        return denoising_loss_per_sample(self, actions, obs, z, generator, cond)


def denoising_loss_per_sample(policy: DiffusionPolicy, actions: Tensor, obs: Tensor, z: Tensor,
                              generator: torch.Generator | None = None,
                              cond: Conditioning | None = None) -> Tensor:
    """EDM denoising loss per sample, σ uniform over the policy's N training levels."""
    sig = policy.sigmas(actions.device, actions.dtype)
    n = randint(0, policy.n_levels, (actions.shape[0],), device=actions.device,
                generator=generator)
    sigma = sig[n]
    eps = randn(actions.shape, device=actions.device, dtype=actions.dtype, generator=generator)
    # Unclamped: a clamp would cut the gradient wherever the prediction leaves [−1, 1].
    pred = policy.denoise(actions + sigma[:, None] * eps, sigma, obs, z, clip=False, cond=cond)
    return edm_weight(sigma, policy.sigma_data) * (pred - actions).pow(2).mean(dim=-1)
