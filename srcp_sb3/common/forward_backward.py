"""Forward-backward (FB) representation: B(s') net and the FB / orthonormality losses.

The forward map F(s, a, z) is :class:`~srcp_sb3.common.successor_features.ForwardMap`.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from srcp_sb3.common.precision import at_least_fp32
from srcp_sb3.common.skills import fb_infer_skill, normalize_skill
from srcp_sb3.common.torch_utils import feature_mlp, mean_offdiag

__all__ = ["BackwardMap", "fb_infer_skill", "fb_loss", "orthonormality_loss"]


class BackwardMap(nn.Module):
    """``B(s) = √d·normalize(Linear(s,512)-LN-Tanh-Linear(512,512)-ReLU-Linear(512,d))``."""

    def __init__(
        self, input_dim: int, z_dim: int = 50, hidden_dim: int = 512, normalize: bool = True
    ) -> None:
        super().__init__()
        self.normalize = normalize
        self.net = feature_mlp(input_dim, z_dim, hidden_dim)

    def forward(self, h: Tensor) -> Tensor:
        b = self.net(h)
        return normalize_skill(b) if self.normalize else b


def fb_loss(
    f1: Tensor,
    f2: Tensor,
    b_next: Tensor,
    target_f1: Tensor,
    target_f2: Tensor,
    target_b: Tensor,
    gamma: float = 0.98,
    discount: Tensor | None = None,
) -> Tensor:
    """FB temporal-difference loss on the B×B matrices ``M_i = F_i·B(s')ᵀ``.

    ``target = min_k F̄_k(s', a', z)·B̄(s')ᵀ`` (elementwise min over heads) and
    ``L = Σ_i [0.5·mean_offdiag((M_i − γ·target)²) − mean(diag M_i)]``.
    ``discount`` (B,), e.g. the dataset discount, scales γ per row.
    """
    with torch.autocast(device_type=f1.device.type, enabled=False):  # fp32 (mixed precision)
        return _fb_loss(*map(at_least_fp32, (f1, f2, b_next, target_f1, target_f2, target_b)),
                        gamma, discount)


def _fb_loss(f1, f2, b_next, target_f1, target_f2, target_b, gamma, discount) -> Tensor:
    with torch.no_grad():
        target = torch.minimum(target_f1 @ target_b.T, target_f2 @ target_b.T)
        g = gamma if discount is None else gamma * discount.reshape(-1, 1).to(target.dtype)
        target = g * target
    loss = f1.new_zeros(())
    for f in (f1, f2):
        m = f @ b_next.T
        loss = loss + 0.5 * mean_offdiag((m - target).pow(2)) - m.diagonal().mean()
    return loss


def orthonormality_loss(b: Tensor) -> Tensor:
    """``mean_offdiag(C²) − 2·mean(diag C)`` with ``C = B·Bᵀ`` (batch rows), in fp32."""
    with torch.autocast(device_type=b.device.type, enabled=False):
        b = at_least_fp32(b)
        c = b @ b.T
        return mean_offdiag(c.pow(2)) - 2.0 * c.diagonal().mean()
