"""Saliency-masked observations o_α for the SRCP dynamics loss.

Guided backprop of ``Q = F1(f(o), a, z)ᵀz`` w.r.t. ``o`` is one forward and one
input-only backward with every ``nn.ReLU`` switched to a guided backward
(captum's ``GuidedBackprop`` gives the same numbers but re-runs the forward).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable, Iterator

import torch
from torch import Tensor, nn

from srcp_sb3.common.successor_features import ForwardMap
from srcp_sb3.common.torch_utils import param_dtype, rand

#: Pixels at or above this per-frame quantile of saliency are kept in o_α (authors': 0.9).
SALIENCY_QUANTILE = 0.9


class _GuidedReLUFunction(torch.autograd.Function):
    """ReLU whose backward lets through only positive gradients at active units."""

    @staticmethod
    def forward(ctx, x: Tensor) -> Tensor:  # type: ignore[override]
        out = x.clamp(min=0)
        ctx.save_for_backward(out)
        return out

    @staticmethod
    def backward(ctx, grad: Tensor) -> Tensor:  # type: ignore[override]
        (out,) = ctx.saved_tensors
        return grad.clamp(min=0).masked_fill(out <= 0, 0.0)


def guided_relu_fn(x: Tensor) -> Tensor:
    """Functional guided ReLU (forward: ReLU; backward: ``relu(grad)·1[x>0]``)."""
    return _GuidedReLUFunction.apply(x)


@contextlib.contextmanager
def guided_relu(*modules: nn.Module) -> Iterator[None]:
    """Within the block, every ``nn.ReLU`` inside ``modules`` uses the guided backward.

    Only ``nn.ReLU`` modules are affected (functional ``relu`` calls are not),
    matching captum's behaviour. The original forwards are restored on exit.
    """
    patched: list[tuple[nn.Module, object]] = []
    seen: set[int] = set()
    try:
        for root in modules:
            for m in root.modules():
                # A ReLU shared by two roots is patched once, or restoring would leak.
                if isinstance(m, nn.ReLU) and id(m) not in seen:
                    seen.add(id(m))
                    patched.append((m, m.__dict__.get("forward")))
                    m.forward = guided_relu_fn  # type: ignore[method-assign]
        yield
    finally:
        for m, old in reversed(patched):
            if old is None:
                del m.forward
            else:
                m.forward = old  # type: ignore[method-assign]


def guided_attribution(
    obs: Tensor, q_fn: Callable[[Tensor], Tensor], modules: Iterable[nn.Module]
) -> Tensor:
    """Guided-backprop attribution ``∂ Σ_b q_fn(obs)_b / ∂ obs`` (per-sample gradients).

    Args:
        obs: observations (uint8 or float, 0..255 scale); not modified.
        q_fn: maps float observations of the same shape to per-sample scalars (B,).
        modules: modules whose ``nn.ReLU`` layers get the guided backward
            (the encoder and ψ).

    Returns:
        Float tensor shaped like ``obs``. Parameter ``.grad`` fields are left untouched.
    """
    x = obs.detach()
    # One float copy to differentiate (``float()`` of integer frames already is one).
    x = x.float() if not x.is_floating_point() else x.clone()
    x.requires_grad_(True)
    with torch.enable_grad(), guided_relu(*modules):
        q = q_fn(x)
        (grad,) = torch.autograd.grad(q.sum(), x)
    return grad


def _upper_quantile(x: Tensor, q: float) -> Tensor:
    """``torch.quantile(x, q, dim=-1, keepdim=True)`` (linear) via ``topk``.

    Only the top ``(1−q)`` share needs ordering, which is several times faster
    than the full sort ``torch.quantile`` does on 64×64 frames.
    """
    n = x.shape[-1]
    pos = torch.tensor(q, dtype=x.dtype) * (n - 1)  # in x's dtype, as torch.quantile
    lo, hi = int(pos.floor()), int(pos.ceil())
    top = x.topk(n - lo, dim=-1).values  # descending; sorted[lo] is last
    v_lo = top[..., -1:]
    v_hi = top[..., -2:-1] if hi > lo else v_lo
    return torch.lerp(v_lo, v_hi, (pos - lo).item())


def saliency_mask(attribution: Tensor, n_frames: int = 3,
                  quantile: float = SALIENCY_QUANTILE) -> Tensor:
    """Boolean mask of the salient pixels, per sample and per stacked frame.

    Per frame the score is max over its channels of |attribution|; pixels with
    score ≥ the frame's ``quantile`` (linear interpolation, as ``torch.quantile``)
    are kept, and the mask is repeated over that frame's channels. A frame with
    an all-zero attribution is kept whole.

    Args:
        attribution: (B, C, H, W) with C divisible by ``n_frames``.
    Returns:
        bool tensor (B, C, H, W).
    """
    b, c, h, w = attribution.shape
    per = c // n_frames
    if per * n_frames != c:
        raise ValueError(f"{c} channels do not split into {n_frames} frames")
    score = attribution.detach().abs().reshape(b, n_frames, per, h * w).amax(dim=2)
    keep = score >= _upper_quantile(score, quantile)
    return keep[:, :, None, :].expand(b, n_frames, per, h * w).reshape(b, c, h, w)


def apply_saliency_mask(
    obs: Tensor, mask: Tensor, generator: torch.Generator | None = None,
    dtype: torch.dtype = torch.float32,
) -> Tensor:
    """Fill the masked-out pixels with one value ~ U(min(obs), max(obs)) of the batch.

    A single fill value is drawn for the whole batch, unrounded as in the authors'
    ``aug_and_encode_salient`` (their float view gets ``random.uniform(min, max)``): integer
    frames come back as ``dtype``, float observations keep theirs.
    """
    x = obs if obs.is_floating_point() else obs.to(dtype)
    lo, hi = x.min(), x.max()
    u = rand((), device=obs.device, dtype=x.dtype, generator=generator)
    return torch.where(mask, x, lo + u * (hi - lo))


def sf_q_value(
    forward_map: ForwardMap, h: Tensor, action: Tensor, z: Tensor, head: int = 0
) -> Tensor:
    """``Q = F_head(h, a, z)ᵀz`` of a ``ForwardMap`` (one head only), shape (B,)."""
    f = forward_map.heads[head](forward_map.embed(h, action, z))
    return (f * z).sum(dim=-1)


def saliency_masked_obs(
    encoder: nn.Module,
    forward_map: ForwardMap,
    obs: Tensor,
    action: Tensor,
    z: Tensor,
    n_frames: int = 3,
    quantile: float = SALIENCY_QUANTILE,
    generator: torch.Generator | None = None,
) -> Tensor:
    """o_α: guided attribution of ``F1(f(o), a, z)ᵀz`` → mask → random fill.

    ``obs`` should be a freshly augmented observation; ``action`` the dataset
    action and ``z`` the batch skills. Pixels (B, C, H, W) are masked per stacked frame
    over ``max_RGB |attr|``, states (B, D) over their dimensions. One guided
    forward/backward pass, no parameter gradients; nothing is differentiated through o_α.
    """

    def q_fn(x: Tensor) -> Tensor:
        return sf_q_value(forward_map, encoder(x), action, z.detach())

    attr = guided_attribution(obs, q_fn, (encoder, forward_map))
    if attr.ndim == 4:
        mask = saliency_mask(attr, n_frames=n_frames, quantile=quantile)
    else:
        flat = attr.reshape(attr.shape[0], 1, 1, -1)
        mask = saliency_mask(flat, n_frames=1, quantile=quantile).reshape(attr.shape)
    return apply_saliency_mask(obs.detach(), mask, generator=generator,
                               dtype=param_dtype(encoder))
