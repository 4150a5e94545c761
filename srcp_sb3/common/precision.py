"""Mixed precision for training: autocast over the convolutions and linear layers, fp32 for
everything whose accuracy matters.

Under ``bf16``/``fp16`` the matrix products run in the low precision. These stay in fp32:
- normalisations (LayerNorm inputs are cast back to fp32);
- each network's output (the last Linear of every MLP, and the encoder's features), so
  every loss, its reduction and the saliency quantile see fp32 tensors;
- linear algebra (``pinv``, ``lstsq``; see :func:`full_precision`);
- the parameters and the optimiser state (autocast never changes them).
``fp16`` needs CUDA and uses a gradient scaler; ``bf16`` runs on CPU (fast only where the CPU
has AVX512-BF16/AMX: elsewhere it is emulated, many times slower, and warns) and on CUDA.
``"auto"`` picks bf16 where the device runs it natively, fp32 elsewhere.
"""

from __future__ import annotations

import contextlib
import functools
import warnings
from collections.abc import Callable

import torch
from torch import Tensor, nn

from srcp_sb3.common.hardware import native_bf16
from srcp_sb3.constants import PRECISION_CHOICES, PRECISIONS  # noqa: F401 - CLI reads .constants

_DTYPES = {"bf16": torch.bfloat16, "fp16": torch.float16}
_warned: set[str] = set()


def resolve_precision(precision: str, device: torch.device, flags: set[str] | None = None) -> str:
    """``"auto"`` → ``"bf16"`` where the device has native bf16, else ``"fp32"``; any other
    value is returned as it is (checked by :func:`check_precision`)."""
    if precision == "auto":
        return "bf16" if native_bf16(device, flags) else "fp32"
    return precision


def check_precision(precision: str, device: torch.device, flags: set[str] | None = None) -> None:
    """Refuse an unknown precision or fp16 off CUDA; warn (once) for bf16 on a CPU that
    would emulate it."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {PRECISION_CHOICES}, got {precision!r}")
    if precision == "fp16" and device.type != "cuda":
        raise ValueError("precision='fp16' needs a CUDA device (it trains with a gradient "
                         "scaler); use 'bf16' on CPU.")
    if precision == "bf16" and device.type == "cpu" and not native_bf16(device, flags) \
            and "bf16-cpu" not in _warned:
        _warned.add("bf16-cpu")
        warnings.warn(
            f"precision='bf16' on a CPU without native bf16 (torch capability "
            f"{torch.backends.cpu.get_cpu_capability()}, no avx512_bf16/amx_bf16): autocast "
            "is emulated and many times slower than fp32 (13x on an AVX2 EPYC); use "
            "precision='fp32' or 'auto'.", UserWarning, stacklevel=3)


def autocast_factory(precision: str,
                     device: torch.device) -> Callable[[], contextlib.AbstractContextManager]:
    """A zero-argument maker of the autocast region of a training step (a no-op for fp32),
    resolved once per model."""
    if precision == "fp32":
        return contextlib.nullcontext
    return functools.partial(torch.autocast, device_type=device.type, dtype=_DTYPES[precision])


def autocast(precision: str, device: torch.device) -> contextlib.AbstractContextManager:
    """The autocast region of a training step (a no-op for fp32)."""
    return autocast_factory(precision, device)()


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
