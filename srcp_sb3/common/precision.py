"""Mixed precision for training: autocast over the convolutions and linear layers, fp32 for
everything whose accuracy matters.

Under ``bf16``/``fp16`` the matrix products run in the low precision. These stay in fp32:
- normalisations (LayerNorm inputs are cast back to fp32);
- each network's output (the last Linear of every MLP, and the encoder's features), so
  every loss, its reduction and the saliency quantile see fp32 tensors;
- linear algebra (``pinv``, ``lstsq``; see :func:`full_precision`);
- the parameters and the optimiser state (autocast never changes them).
``fp16`` needs CUDA and uses a gradient scaler; ``bf16`` runs on CPU (fast where the CPU has
AVX512-BF16/AMX) and on CUDA.
"""

from __future__ import annotations

import contextlib

import torch
from torch import Tensor, nn

PRECISIONS = ("fp32", "bf16", "fp16")
_DTYPES = {"bf16": torch.bfloat16, "fp16": torch.float16}


def check_precision(precision: str, device: torch.device) -> None:
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {PRECISIONS}, got {precision!r}")
    if precision == "fp16" and device.type != "cuda":
        raise ValueError("precision='fp16' needs a CUDA device (it trains with a gradient "
                         "scaler); use 'bf16' on CPU.")


def autocast(precision: str, device: torch.device) -> contextlib.AbstractContextManager:
    """The autocast region of a training step (a no-op for fp32)."""
    if precision == "fp32":
        return contextlib.nullcontext()
    return torch.autocast(device_type=device.type, dtype=_DTYPES[precision])


def at_least_fp32(x: Tensor) -> Tensor:
    """``x`` in fp32, or left as it is when already fp32 or float64 (a float64 model, as in
    the CPU-independent regression test, must not be rounded to fp32 on the way)."""
    return x if x.dtype in (torch.float32, torch.float64) else x.float()


def full_precision(x: Tensor) -> tuple[contextlib.AbstractContextManager, Tensor]:
    """``(context, x in fp32 or better)``: linear algebra on ``x`` at full precision, even
    inside autocast (float64 stays float64)."""
    return torch.autocast(device_type=x.device.type, enabled=False), at_least_fp32(x)


def _to_float(module: nn.Module, inputs, output):
    if isinstance(output, Tensor):
        return at_least_fp32(output)
    return output


def _inputs_to_float(module: nn.Module, inputs):
    return tuple(at_least_fp32(x) if isinstance(x, Tensor) else x for x in inputs)


def keep_fp32_boundaries(model: nn.Module, encoder: nn.Module | None = None) -> list:
    """Hooks that keep normalisations and network outputs in fp32 under autocast (harmless
    in fp32). Returns the hook handles."""
    handles = []
    for module in model.modules():
        if isinstance(module, nn.LayerNorm):
            handles.append(module.register_forward_pre_hook(_inputs_to_float))
        if isinstance(module, nn.Sequential):
            linears = [m for m in module if isinstance(m, nn.Linear)]
            if linears and not isinstance(module[-1], nn.Sequential):
                handles.append(linears[-1].register_forward_hook(_to_float))
    if encoder is not None:
        handles.append(encoder.register_forward_hook(_to_float))
    return handles
