"""``torch.compile`` for the networks of a policy (``SRCP(compile=True)``).

Each maximal ``nn.Sequential`` (every MLP, the conv stack) and the encoder are compiled in
place with ``nn.Module.compile``: parameters and state-dict keys are unchanged, so saving,
loading and the optimisers see the same modules. The guided-backprop ReLU of the saliency
pass swaps a module's ``forward``; dynamo guards on it and compiles that variant separately.

Measured on a 2-core CPU it does not pay (README, "Benchmarks"); it is meant for CUDA.
"""

from __future__ import annotations

from typing import Any

from torch import nn

#: What ``compile=True`` means: torch.compile's own defaults (inductor).
DEFAULT_OPTIONS: dict[str, Any] = {}


def compile_options(compile: bool | dict[str, Any] | None) -> dict[str, Any] | None:
    """``None`` for no compile, else the ``torch.compile`` keyword arguments."""
    if compile is None or compile is False:
        return None
    if compile is True:
        return dict(DEFAULT_OPTIONS)
    if isinstance(compile, dict):
        return dict(compile)
    raise ValueError(f"compile must be a bool or a dict of torch.compile options (e.g. "
                     f"{{'mode': 'max-autotune'}}), got {compile!r}")


def compile_networks(root: nn.Module, options: dict[str, Any],
                     extra: tuple[nn.Module | None, ...] = ()) -> list[str]:
    """Compile ``extra`` and every ``nn.Sequential`` of ``root`` not inside another one;
    returns the compiled modules' names."""
    names = {id(m): n for n, m in root.named_modules()}
    done: list[str] = []
    for module in extra:
        if module is not None:
            module.compile(**options)
            done.append(names.get(id(module), type(module).__name__))
    skip: set[int] = set()
    for name, module in root.named_modules():
        if id(module) in skip:
            continue
        if isinstance(module, nn.Sequential):
            skip.update(id(m) for m in module.modules())
            module.compile(**options)
            done.append(name)
    return done
