"""Skill vectors z: training-time sampling/mixing and zero-shot inference.

All skills live on the sphere of radius √d.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor

from srcp_sb3.common.precision import full_precision
from srcp_sb3.common.torch_utils import rand, randn


def normalize_skill(z: Tensor) -> Tensor:
    """``√d · z / ‖z‖`` along the last dim."""
    return math.sqrt(z.shape[-1]) * F.normalize(z, dim=-1)


def sample_skills(
    batch_size: int,
    z_dim: int,
    generator: torch.Generator | None = None,
    device: torch.device | str = "cpu",
    dtype: torch.dtype = torch.float32,
) -> Tensor:
    """``√d · normalize(N(0, I))``, shape (batch_size, z_dim)."""
    z = randn((batch_size, z_dim), device=torch.device(device), dtype=dtype, generator=generator)
    return normalize_skill(z)


def mix_skills(
    z: Tensor, new_z: Tensor, mix_ratio: float = 0.5, generator: torch.Generator | None = None
) -> Tensor:
    """Replace each row of ``z`` by the row of ``new_z`` with probability ``mix_ratio``.

    Returns a new tensor; ``new_z`` is detached.
    """
    pick = rand((z.shape[0], 1), device=z.device, generator=generator) < mix_ratio
    return torch.where(pick, new_z.detach().to(z.dtype), z)


def features_to_skills(phi: Tensor) -> Tensor:
    """``√d · normalize(φ · pinv(φᵀφ / B))``: skills that φ-rows "point to"."""
    fp32, phi = full_precision(phi.detach())
    with fp32:  # pinv has no low-precision kernel, and needs the accuracy
        cov = phi.T @ phi / phi.shape[0]
        return normalize_skill(phi @ torch.linalg.pinv(cov))


def mix_skills_from_features(
    z: Tensor,
    phi_next_perm: Tensor,
    mix_ratio: float = 0.5,
    generator: torch.Generator | None = None,
) -> Tensor:
    """HILP skill mixing: a ``mix_ratio`` share of z becomes ``features_to_skills(φ(s'_perm))``.

    ``phi_next_perm``: φ of the batch's next states in random order, (B, d); the
    covariance is that of the whole batch.
    """
    return mix_skills(z, features_to_skills(phi_next_perm), mix_ratio, generator)


#: The SRCP agents keep rewards ≥ this quantile for HILP-feature inference (``srcp.py``).
REWARD_QUANTILE = 0.9


def infer_skill_from_rewards(phi: Tensor, rewards: Tensor,
                             quantile: float | None = REWARD_QUANTILE) -> Tensor:
    """Zero-shot skill: ``√d · normalize(lstsq(φ, r))``.

    Args:
        phi: φ(f(next_obs)) of the labelled transitions, (N, d).
        rewards: (N,) or (N, 1).
        quantile: keep only transitions with reward ≥ this quantile (the
            authors' filter); ``None`` uses all of them.
    Returns:
        z, shape (d,).
    """
    fp32, phi = full_precision(phi.detach())
    with fp32:
        r = rewards.detach().reshape(-1).to(phi.dtype)
        if quantile is not None:
            keep = r >= torch.quantile(r, quantile)
            phi, r = phi[keep], r[keep]
        # z's direction does not depend on the reward scale; tiny rewards (a gaussian
        # tolerance's tails, ~1e-20) would otherwise give a z below normalize's epsilon.
        # Solved in float64: float32 LAPACK rounds by the inputs' memory alignment, so one
        # batch gave a z differing in the 5th digit from call to call (ill-conditioned φ).
        wide = phi.dtype if phi.device.type == "mps" else torch.float64  # MPS has no float64
        z = torch.linalg.lstsq(phi.to(wide), _unit_scale(r).to(wide)[:, None]).solution[:, 0]
        return normalize_skill(z.to(phi.dtype))


def goal_skill(phi_s: Tensor, phi_g: Tensor) -> Tensor:
    """Goal reaching: ``√d · normalize(φ(g) − φ(s))``."""
    return normalize_skill(phi_g - phi_s)


def fb_infer_skill(backward: Tensor, rewards: Tensor) -> Tensor:
    """FB zero-shot skill: ``√d · normalize(mean_i r_i · B(s'_i))``, shape (d,).

    ``backward``: B(s') of the labelled transitions, (N, d); ``rewards`` (N,) or (N, 1).
    """
    r = _unit_scale(rewards.detach().reshape(-1, 1).to(backward.dtype))
    return normalize_skill((r * backward.detach()).mean(dim=0))


def _unit_scale(r: Tensor) -> Tensor:
    """``r / max|r|`` (``r`` itself when it is all zeros)."""
    peak = r.abs().max()
    return r / peak if peak > 0 else r
