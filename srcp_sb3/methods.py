"""The paper's methods as configurations of one agent (docs/design.md §5).

| method      | features / SR | encoder trained by | actor         | class      |
| ----------- | ------------- | ------------------ | ------------- | ---------- |
| srcp        | HILP φ + ψ    | saliency dynamics  | consistency   | `SRCP`     |
| srcp_fb     | FB            | saliency dynamics  | consistency   | `SRCPFB`   |
| srcp_no_se  | HILP φ + ψ    | SR losses          | consistency   |            |
| srcp_no_cp  | HILP φ + ψ    | saliency dynamics  | DDPG          |            |
| hilp        | HILP φ + ψ    | SR losses          | DDPG          | `HILP`     |
| fb          | FB            | FB losses          | DDPG          | `FB`       |

Each class is `SRCP` with that row's switches as defaults; any switch can still be passed.
HILP and FB default to the authors' encoder without the 512-d trunk.
"""

from __future__ import annotations

from typing import ClassVar

from .srcp.presets import DOMAIN_PRESETS, METHODS, PRESETS, domain_preset, method_kwargs
from .srcp.srcp import SRCP

__all__ = ["DOMAIN_PRESETS", "FB", "HILP", "METHODS", "PRESETS", "SRCPFB", "domain_preset",
           "method_kwargs"]


class _Configured(SRCP):
    preset: ClassVar[str]

    def __init__(self, policy, env=None, *args, **kwargs):
        super().__init__(policy, env, *args, **{**METHODS[self.preset], **kwargs})


class HILP(_Configured):
    """HILP: Hilbert features φ + successor features ψ, SR-trained encoder, DDPG actor."""

    preset = "hilp"


class FB(_Configured):
    """Forward-backward representations, FB-trained encoder, DDPG actor."""

    preset = "fb"


class SRCPFB(_Configured):
    """SRCP(FB): FB inside SRCP (saliency-dynamics encoder, consistency policy)."""

    preset = "srcp_fb"
