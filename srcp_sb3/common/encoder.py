"""Observation encoders and DrQ random-shift augmentation.

``PixelEncoder`` is the SRCP/DrQ CNN; ``StateEncoder`` lets state-based
(MlpPolicy) agents reuse every other building block unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn

from srcp_sb3.common.torch_utils import param_dtype, randint, weight_init


class PixelEncoder(nn.Module):
    """DrQ CNN: ``obs/255 - 0.5`` → Conv(C→32, 3, s2) → 3×Conv(32→32, 3, s1), ReLU each.

    With ``trunk=True`` (SRCP default) the flat conv features go through
    ``Linear(flat, repr_dim)-LayerNorm-Tanh``; without it (the authors' HILP/FB)
    ``repr_dim`` is the flat size (20000 for 9×64×64).

    Accepts uint8 or float observations on the 0..255 scale, shape (B, C, H, W).
    """

    def __init__(
        self,
        obs_shape: Sequence[int] = (9, 64, 64),
        n_filters: int = 32,
        n_layers: int = 4,
        trunk: bool = True,
        repr_dim: int = 512,
        channels_last: bool = False,
    ) -> None:
        super().__init__()
        c, h, w = obs_shape
        self.obs_shape = (c, h, w)
        self.channels_last = channels_last
        layers: list[nn.Module] = [nn.Conv2d(c, n_filters, 3, stride=2), nn.ReLU()]
        for _ in range(n_layers - 1):
            layers += [nn.Conv2d(n_filters, n_filters, 3, stride=1), nn.ReLU()]
        self.convnet = nn.Sequential(*layers)
        with torch.no_grad():
            self.flat_dim = int(self.convnet(torch.zeros(1, c, h, w)).numel())
        if trunk:
            self.trunk: nn.Module = nn.Sequential(
                nn.Linear(self.flat_dim, repr_dim), nn.LayerNorm(repr_dim), nn.Tanh()
            )
            self.repr_dim = repr_dim
        else:
            self.trunk = nn.Identity()
            self.repr_dim = self.flat_dim
        self.apply(weight_init)
        if channels_last:
            self.convnet.to(memory_format=torch.channels_last)

    def forward(self, obs: Tensor) -> Tensor:
        x = obs.to(param_dtype(self))
        # In place on the fresh float copy of integer frames (saves two full-size
        # temporaries per pass); out of place when x is the caller's tensor or needs grad.
        x = x.div_(255.0) if x is not obs and not x.requires_grad else x / 255.0
        x = x.sub_(0.5)
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        h = self.convnet(x).flatten(1)
        return self.trunk(h)


class StateEncoder(nn.Module):
    """Encoder for state vectors: ``Linear-ReLU-Linear-LayerNorm-Tanh`` or identity.

    With ``identity=True`` the state itself is the representation
    (``repr_dim == obs_dim``), cast to the module's float dtype.
    """

    def __init__(
        self,
        obs_dim: int,
        repr_dim: int = 512,
        hidden_dim: int = 1024,
        identity: bool = False,
    ) -> None:
        super().__init__()
        self.obs_dim = obs_dim
        self.identity = identity
        if identity:
            self.net: nn.Module = nn.Identity()
            self.repr_dim = obs_dim
            # Keeps a dtype/device anchor for the identity case.
            self.register_buffer("_anchor", torch.zeros(()), persistent=False)
        else:
            self.net = nn.Sequential(
                nn.Linear(obs_dim, hidden_dim),
                nn.ReLU(),
                nn.Linear(hidden_dim, repr_dim),
                nn.LayerNorm(repr_dim),
                nn.Tanh(),
            )
            self.repr_dim = repr_dim
            self.apply(weight_init)

    def forward(self, obs: Tensor) -> Tensor:
        dtype = self._anchor.dtype if self.identity else param_dtype(self)
        return self.net(obs.to(dtype).flatten(1))


def fused_encode(encoder: nn.Module, *batches: Tensor) -> tuple[Tensor, ...]:
    """Encode several batches (e.g. obs, next_obs, future_obs) in one forward pass.

    Every layer is per-sample (no batch norm), so this equals separate calls
    while running the convolutions once on a larger batch.
    """
    sizes = [b.shape[0] for b in batches]
    h = encoder(torch.cat(batches, dim=0))
    return tuple(h.split(sizes, dim=0))


def random_shift(x: Tensor, pad: int = 3, generator: torch.Generator | None = None) -> Tensor:
    """DrQ random shift: replicate-pad by ``pad`` and crop back at a random offset.

    Each sample gets its own integer shift in ``[-pad, pad]`` per axis. This is
    what DrQ's ``grid_sample`` computes, done as an index gather so it works on
    uint8 frames, needs no float copy and is differentiable for float input.
    """
    if pad == 0:
        return x
    n, c, h, w = x.shape
    shift = randint(0, 2 * pad + 1, (2, n), device=x.device, generator=generator) - pad
    rows = (torch.arange(h, device=x.device)[None] + shift[0][:, None]).clamp_(0, h - 1)
    cols = (torch.arange(w, device=x.device)[None] + shift[1][:, None]).clamp_(0, w - 1)
    idx = (rows[:, :, None] * w + cols[:, None, :]).reshape(n, 1, h * w).expand(n, c, h * w)
    return x.reshape(n, c, h * w).gather(2, idx).reshape(n, c, h, w)
