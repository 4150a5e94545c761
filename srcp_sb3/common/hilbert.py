"""HILP basic features φ: a Hilbert representation trained by expectile value learning.

V(s, g) = −‖φ(s) − φ(g)‖ is a goal-conditioned value; two φ nets with EMA
targets act as a double-V ensemble. Downstream ψ uses φ(s) = φ1(s) − mean.
"""

from __future__ import annotations

import copy
from typing import NamedTuple

import torch
from torch import Tensor, nn

from srcp_sb3.common.precision import at_least_fp32
from srcp_sb3.common.successor_features import soft_update
from srcp_sb3.common.torch_utils import feature_mlp


def hilbert_phi_net(repr_dim: int, z_dim: int = 50, hidden_dim: int = 512) -> nn.Sequential:
    """``Linear(repr,512)-LN-Tanh-Linear(512,512)-ReLU-Linear(512,z_dim)``."""
    return feature_mlp(repr_dim, z_dim, hidden_dim)


def hilbert_value(phi_s: Tensor, phi_g: Tensor) -> Tensor:
    """``V(s, g) = −sqrt(max(‖φ(s) − φ(g)‖², 1e-6))``, shape (B,)."""
    sq = (phi_s - phi_g).pow(2).sum(dim=-1)
    return -sq.clamp(min=1e-6).sqrt()


def states_equal(s: Tensor, g: Tensor, atol: float = 1e-6) -> Tensor:
    """Per-sample ``s == g`` (L2 distance of the flattened inputs below ``atol``)."""
    d = (at_least_fp32(s.flatten(1)) - at_least_fp32(g.flatten(1))).pow(2).sum(dim=-1).sqrt()
    return d < atol


class HilbertFeatures(nn.Module):
    """Two φ nets with EMA targets and the running mean of φ1 used downstream.

    Targets are frozen copies; update them with ``soft_update_targets``.
    """

    running_mean: Tensor

    def __init__(self, repr_dim: int, z_dim: int = 50, hidden_dim: int = 512) -> None:
        super().__init__()
        self.z_dim = z_dim
        self.phi1 = hilbert_phi_net(repr_dim, z_dim, hidden_dim)
        self.phi2 = hilbert_phi_net(repr_dim, z_dim, hidden_dim)
        self.phi1_target = copy.deepcopy(self.phi1).requires_grad_(False)
        self.phi2_target = copy.deepcopy(self.phi2).requires_grad_(False)
        self.register_buffer("running_mean", torch.zeros(z_dim))

    def forward(self, h: Tensor) -> Tensor:
        """Downstream feature ``φ(s) = φ1(s) − running_mean``."""
        return self.phi1(h) - self.running_mean

    @torch.no_grad()
    def update_running_mean(self, phi1_batch: Tensor, momentum: float = 0.995) -> None:
        """EMA of the batch mean of φ1: ``m ← momentum·m + (1−momentum)·mean(φ1)``."""
        batch_mean = phi1_batch.detach().mean(dim=0).to(self.running_mean)
        self.running_mean.mul_(momentum).add_(batch_mean, alpha=1.0 - momentum)

    @torch.no_grad()
    def soft_update_targets(self, tau: float = 0.005) -> None:
        soft_update(self.phi1_target, self.phi1, tau)
        soft_update(self.phi2_target, self.phi2, tau)


def expectile_value_loss(
    v1: Tensor,
    v2: Tensor,
    v1_target: Tensor,
    v2_target: Tensor,
    next_v1_target: Tensor,
    next_v2_target: Tensor,
    is_goal: Tensor,
    gamma: float = 0.96,
    expectile: float = 0.5,
) -> tuple[Tensor, Tensor]:
    """HILP/IQL expectile loss on goal-conditioned values; all inputs shape (B,).

    ``r = −1`` except 0 when s == g, ``mask = 1 − 1[s == g]``;
    ``q = r + γ·mask·min(V1_t, V2_t)(s', g)``, ``adv = q − mean(V1_t, V2_t)(s, g)``,
    ``q_i = r + γ·mask·V_i_t(s', g)`` and
    ``L = Σ_i mean(|τ − 1[adv < 0]|·(q_i − V_i(s, g))²)``.

    Args:
        v1, v2: online V_i(s, g) (with grad).
        v1_target, v2_target: target V_i_t(s, g).
        next_v1_target, next_v2_target: target V_i_t(s', g).
        is_goal: bool, s == g.
    Returns:
        (loss, advantage); the advantage is detached, for logging.
    """
    goal = is_goal.to(v1.dtype)
    reward = goal - 1.0
    mask = 1.0 - goal
    v1_t, v2_t = v1_target.detach(), v2_target.detach()
    nv1_t, nv2_t = next_v1_target.detach(), next_v2_target.detach()
    q = reward + gamma * mask * torch.minimum(nv1_t, nv2_t)
    adv = q - 0.5 * (v1_t + v2_t)
    weight = (expectile - (adv < 0).to(adv.dtype)).abs()
    q1 = reward + gamma * mask * nv1_t
    q2 = reward + gamma * mask * nv2_t
    loss = (weight * (q1 - v1).pow(2)).mean() + (weight * (q2 - v2).pow(2)).mean()
    return loss, adv


class HilbertLoss(NamedTuple):
    loss: Tensor
    value: Tensor  # mean online V1(s, g), detached
    advantage: Tensor  # per-sample, detached
    phi1_obs: Tensor  # online φ1(s), detached: feed to update_running_mean


def hilbert_feature_loss(
    features: HilbertFeatures,
    h: Tensor,
    next_h: Tensor,
    goal_h: Tensor,
    is_goal: Tensor,
    gamma: float = 0.96,
    expectile: float = 0.5,
) -> HilbertLoss:
    """φ loss from encodings of s, s' and g (pass detached encodings for SRCP).

    s and g share one pass through each online net; s, s' and g one pass
    through each target net.
    """
    n = h.shape[0]
    sg = torch.cat([h, goal_h], dim=0)
    p1 = features.phi1(sg)
    p2 = features.phi2(sg)
    v1 = hilbert_value(p1[:n], p1[n:])
    v2 = hilbert_value(p2[:n], p2[n:])
    with torch.no_grad():
        ssg = torch.cat([h, next_h, goal_h], dim=0)
        t1 = features.phi1_target(ssg).split(n)
        t2 = features.phi2_target(ssg).split(n)
        v1_t, v2_t = hilbert_value(t1[0], t1[2]), hilbert_value(t2[0], t2[2])
        nv1_t, nv2_t = hilbert_value(t1[1], t1[2]), hilbert_value(t2[1], t2[2])
    loss, adv = expectile_value_loss(
        v1, v2, v1_t, v2_t, nv1_t, nv2_t, is_goal, gamma=gamma, expectile=expectile
    )
    return HilbertLoss(loss, v1.detach().mean(), adv.detach(), p1[:n].detach())
