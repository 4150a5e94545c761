"""Deterministic skill-conditioned actor (HILP/FB baselines, SRCP "w/o CP")."""

from __future__ import annotations

from typing import ClassVar

import torch
from torch import Tensor, nn

from srcp_sb3.common.torch_utils import mlp_ntanh, randn, weight_init

#: The baselines' training noise: std and clip of the truncated normal (DrQ-v2's).
NOISE_STD = 0.2
NOISE_CLIP = 0.3


class DDPGActor(nn.Module):
    """μ(s, z): obs and obs‖z embeddings as in ψ, then
    ``Linear(1024,1024)-ReLU-Linear(1024,A)-tanh``."""

    #: The authors act with the mean at evaluation (``act(..., eval_mode=True)``).
    eval_deterministic: ClassVar[bool] = True

    def __init__(
        self,
        repr_dim: int,
        action_dim: int,
        z_dim: int = 50,
        hidden_dim: int = 1024,
        embed_dim: int = 512,
    ) -> None:
        super().__init__()
        self.action_dim = action_dim
        self.obs_net = mlp_ntanh(repr_dim, hidden_dim, embed_dim, out_relu=True)
        self.obs_z_net = mlp_ntanh(repr_dim + z_dim, hidden_dim, embed_dim, out_relu=True)
        self.policy = nn.Sequential(
            nn.Linear(2 * embed_dim, hidden_dim), nn.ReLU(), nn.Linear(hidden_dim, action_dim)
        )
        self.apply(weight_init)

    def forward(self, h: Tensor, z: Tensor) -> Tensor:
        """Mean action in (−1, 1), shape (B, A)."""
        e = torch.cat([self.obs_net(h), self.obs_z_net(torch.cat([h, z], dim=-1))], dim=-1)
        return torch.tanh(self.policy(e))


def truncated_normal_action(
    mean: Tensor,
    std: float = NOISE_STD,
    clip: float | None = NOISE_CLIP,
    generator: torch.Generator | None = None,
    eps: float = 1e-6,
) -> Tensor:
    """``clamp(μ + clamp(std·ε, −clip, clip), −1+eps, 1−eps)`` (URLB's
    ``TruncatedNormal(μ, std).sample(clip)``; ``clip=None``: unclipped noise); gradient flows
    to μ."""
    noise = std * randn(mean.shape, device=mean.device, dtype=mean.dtype, generator=generator)
    if clip is not None:
        noise = noise.clamp(-clip, clip)
    x = mean + noise
    # Straight-through clamp: bounded value, identity gradient (as DrQ's TruncatedNormal).
    return x - x.detach() + x.detach().clamp(-1.0 + eps, 1.0 - eps)

