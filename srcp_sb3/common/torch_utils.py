"""Small torch helpers shared by the SRCP building blocks."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence

import torch
from torch import Tensor, nn


@contextlib.contextmanager
def seeded_global_stream(seed: int) -> Iterator[None]:
    """torch's global random stream seeded with ``seed`` inside, and the caller's restored
    after: an episode whose actor samples (``predict(deterministic=False)``) is then a function
    of its seed, and draws outside it are unchanged."""
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        yield


def weight_init(module: nn.Module) -> None:
    """DrQ-style init: orthogonal weights, zero bias, ReLU gain for convolutions.

    Use as ``net.apply(weight_init)``.
    """
    if isinstance(module, nn.Linear):
        nn.init.orthogonal_(module.weight.data)
        if module.bias is not None:
            module.bias.data.fill_(0.0)
    elif isinstance(module, (nn.Conv2d, nn.ConvTranspose2d)):
        nn.init.orthogonal_(module.weight.data, nn.init.calculate_gain("relu"))
        if module.bias is not None:
            module.bias.data.fill_(0.0)


class Mish(nn.Module):
    """``x·tanh(softplus(x))``. On CPU this composite is ~3× faster forward+backward than
    ATen's fused ``mish`` kernel (measured in torch 2.13); elsewhere the fused one is used."""

    def forward(self, x: Tensor) -> Tensor:
        if x.device.type == "cpu":
            return x * torch.tanh(torch.nn.functional.softplus(x))
        return torch.nn.functional.mish(x)


def _gen_device(generator: torch.Generator | None, device: torch.device) -> torch.device:
    # A generator only draws on its own device; the result is moved afterwards.
    return generator.device if generator is not None else device


def _draw(fn, shape: Sequence[int], device: torch.device, dtype: torch.dtype,
          generator: torch.Generator | None) -> Tensor:
    gd = _gen_device(generator, device)
    return fn(tuple(shape), generator=generator, device=gd, dtype=dtype).to(device)


def randn(shape: Sequence[int], *, device: torch.device, dtype: torch.dtype = torch.float32,
          generator: torch.Generator | None = None) -> Tensor:
    """Standard normal samples on ``device``, drawn from ``generator`` if given."""
    return _draw(torch.randn, shape, device, dtype, generator)


def rand(shape: Sequence[int], *, device: torch.device, dtype: torch.dtype = torch.float32,
         generator: torch.Generator | None = None) -> Tensor:
    """Uniform [0, 1) samples on ``device``, drawn from ``generator`` if given."""
    return _draw(torch.rand, shape, device, dtype, generator)


def randint(
    low: int,
    high: int,
    shape: Sequence[int],
    *,
    device: torch.device,
    generator: torch.Generator | None = None,
) -> Tensor:
    """Integers uniform in [low, high) on ``device``, drawn from ``generator`` if given."""
    gd = _gen_device(generator, device)
    return torch.randint(low, high, tuple(shape), generator=generator, device=gd).to(device)


def randperm(n: int, *, device: torch.device, generator: torch.Generator | None = None) -> Tensor:
    """Random permutation of ``range(n)`` on ``device``."""
    gd = _gen_device(generator, device)
    return torch.randperm(n, generator=generator, device=gd).to(device)


def mlp_ntanh(in_dim: int, hidden_dim: int, out_dim: int, out_relu: bool = False) -> nn.Sequential:
    """``Linear-LayerNorm-Tanh-Linear`` (optionally ``-ReLU``): ψ/actor embeddings."""
    layers: list[nn.Module] = [
        nn.Linear(in_dim, hidden_dim),
        nn.LayerNorm(hidden_dim),
        nn.Tanh(),
        nn.Linear(hidden_dim, out_dim),
    ]
    if out_relu:
        layers.append(nn.ReLU())
    return nn.Sequential(*layers)


def feature_mlp(in_dim: int, out_dim: int, hidden_dim: int = 512) -> nn.Sequential:
    """``Linear-LN-Tanh-Linear-ReLU-Linear``, orthogonal init: the authors' φ, B and μ nets
    (their ``mlp(in, h, "ntanh", h, "relu", out)``)."""
    net = nn.Sequential(
        nn.Linear(in_dim, hidden_dim),
        nn.LayerNorm(hidden_dim),
        nn.Tanh(),
        nn.Linear(hidden_dim, hidden_dim),
        nn.ReLU(),
        nn.Linear(hidden_dim, out_dim),
    )
    net.apply(weight_init)
    return net


def mlp(in_dim: int, hidden_dim: int, out_dim: int, n_hidden: int = 2) -> nn.Sequential:
    """``n_hidden`` ReLU layers of ``hidden_dim`` then a linear output."""
    layers: list[nn.Module] = []
    dim = in_dim
    for _ in range(n_hidden):
        layers += [nn.Linear(dim, hidden_dim), nn.ReLU()]
        dim = hidden_dim
    layers.append(nn.Linear(dim, out_dim))
    return nn.Sequential(*layers)


def mean_offdiag(m: Tensor) -> Tensor:
    """Mean of the off-diagonal entries of a square matrix."""
    n = m.shape[0]
    if n < 2:
        return m.new_zeros(())
    return (m.sum() - m.diagonal().sum()) / (n * (n - 1))


def param_dtype(module: nn.Module) -> torch.dtype:
    """Floating dtype of a module's parameters (float32 if it has none)."""
    for p in module.parameters():
        return p.dtype
    return torch.float32


@contextlib.contextmanager
def frozen(*modules: nn.Module) -> Iterator[None]:
    """Temporarily stop parameter gradients of ``modules``.

    Gradients still flow *through* them to their inputs (e.g. actor loss through
    ψ to the action) but their weight gradients are neither computed nor stored.
    """
    params = [p for m in modules for p in m.parameters()]
    flags = [p.requires_grad for p in params]
    try:
        for p in params:
            p.requires_grad_(False)
        yield
    finally:
        for p, f in zip(params, flags, strict=True):
            p.requires_grad_(f)
