"""``make_grid`` / ``save_image`` placeholders (debug images only)."""

from typing import Any

import torch


def make_grid(tensor: Any, nrow: int = 8, **kwargs: Any) -> torch.Tensor:
    """Images side by side (no padding): enough for the authors' debug grids."""
    if isinstance(tensor, (list, tuple)):
        tensor = torch.stack(list(tensor))
    if tensor.dim() == 3:
        tensor = tensor.unsqueeze(0)
    return torch.cat(list(tensor), dim=-1)


def save_image(tensor: Any, fp: Any, **kwargs: Any) -> None:
    """Writes nothing: the harness never needs the debug images."""
