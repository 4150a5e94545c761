"""ICM forward/inverse dynamics model and the SRCP representation loss.

This loss is the only one that trains the SRCP encoder.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor, nn

from srcp_sb3.common.precision import at_least_fp32
from srcp_sb3.common.torch_utils import weight_init

#: Weight β of the saliency-masked dynamics terms (authors': 0.5).
SALIENCY_BETA = 0.5


class ICM(nn.Module):
    """Forward model ``(h, a) → h'`` and inverse model ``(h, h') → a`` (tanh-bounded)."""

    def __init__(self, repr_dim: int, action_dim: int, hidden_dim: int = 1024) -> None:
        super().__init__()
        self.forward_net = nn.Sequential(
            nn.Linear(repr_dim + action_dim, hidden_dim),
            nn.ReLU(),
            nn.Linear(hidden_dim, repr_dim),
        )
        self.inverse_net = nn.Sequential(
            nn.Linear(2 * repr_dim, hidden_dim),
            nn.ReLU(),
            nn.Linear(hidden_dim, action_dim),
            nn.Tanh(),
        )
        self.apply(weight_init)

    def forward(self, h: Tensor, action: Tensor, next_h: Tensor) -> tuple[Tensor, Tensor]:
        """Returns (predicted next encoding, predicted action)."""
        next_h_hat = self.forward_net(torch.cat([h, action], dim=-1))
        action_hat = self.inverse_net(torch.cat([h, next_h], dim=-1))
        return next_h_hat, action_hat


def _per_sample_err(pred: Tensor, target: Tensor, squared: bool) -> Tensor:
    if squared:
        return (pred - target).pow(2).sum(dim=-1)
    # vector_norm has a finite (zero) gradient at a perfect prediction.
    return torch.linalg.vector_norm(pred - target, dim=-1)


def icm_errors(
    icm: ICM, h: Tensor, action: Tensor, next_h: Tensor, squared: bool = False
) -> tuple[Tensor, Tensor]:
    """(forward error, inverse error): per-sample L2 norm averaged over the batch.

    ``squared=True`` uses squared norms (the paper's text); the authors' code
    uses the plain norm. ``next_h`` is used as given (detach it beforehand).
    """
    next_h_hat, action_hat = icm(h, action, next_h)
    fwd = _per_sample_err(next_h_hat, next_h, squared).mean()
    inv = _per_sample_err(action_hat, action, squared).mean()
    return fwd, inv


class RepresentationLoss(NamedTuple):
    loss: Tensor
    forward: Tensor
    inverse: Tensor
    forward_masked: Tensor
    inverse_masked: Tensor


def representation_loss(
    icm: ICM,
    h: Tensor,
    h_masked: Tensor,
    action: Tensor,
    next_h: Tensor,
    beta: float = SALIENCY_BETA,
    squared: bool = False,
) -> RepresentationLoss:
    """``L_rep = fwd(o) + inv(o) + β·(fwd(o_α) + inv(o_α))``.

    Args:
        icm: the dynamics model.
        h: online encoding of the augmented o (with grad).
        h_masked: online encoding of the saliency-masked o_α (with grad).
        action: dataset action.
        next_h: online encoding of the augmented o'; detached here (no target
            encoder), both as the forward target and as the inverse input.
        beta: weight of the saliency terms.
        squared: squared L2 errors (paper text) instead of norms (authors' code).
    """
    n = h.shape[0]
    next_h = next_h.detach().repeat(2, 1)
    action = action.repeat(2, 1)
    # o and o_α share one pass through the ICM.
    next_h_hat, action_hat = icm(torch.cat([h, h_masked], dim=0), action, next_h)
    f = _per_sample_err(next_h_hat, next_h, squared)
    i = _per_sample_err(action_hat, action, squared)
    fwd, fwd_m = f[:n].mean(), f[n:].mean()
    inv, inv_m = i[:n].mean(), i[n:].mean()
    loss = fwd + inv + beta * (fwd_m + inv_m)
    return RepresentationLoss(loss, fwd, inv, fwd_m, inv_m)


def std_floor_penalty(h: Tensor, floor: float) -> Tensor:
    """``mean_j relu(floor − std_j(h))``: the encoding's per-dimension spread over the batch
    kept above ``floor`` (VICReg's variance term). A dynamics loss alone can shrink that
    spread, and features read from the encoding must then amplify ever smaller differences.
    Beyond the paper: the authors' loss has no such term (``floor`` 0 adds nothing)."""
    if floor <= 0:
        return h.new_zeros(())
    std = (at_least_fp32(h).var(dim=0) + 1e-4).sqrt()  # ε: a finite gradient at std 0
    return torch.relu(floor - std).mean()
