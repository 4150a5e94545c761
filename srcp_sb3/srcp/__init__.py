"""SRCP as a Stable-Baselines3 algorithm (layout as in sb3-contrib)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from srcp_gym._lazy import lazy_attributes

# Imported on first use (PEP 562): they load torch, and the CLI's parsers read the leaf
# `presets` module of this package.
_LAZY = {"ACTORS": "actors", "BASIC_FEATURES": "basic_features",
         "ENCODER_OBJECTIVES": "encoder_objectives", "REPRESENTATIONS": "representations"}
_LAZY = {name: f"srcp_sb3.srcp.components.{module}" for name, module in _LAZY.items()}
_LAZY.update(dict.fromkeys(("CnnPolicy", "MlpPolicy", "SRCPPolicy"), "srcp_sb3.srcp.policies"))
_LAZY.update(dict.fromkeys(("SRCP", "NonFiniteLossError"), "srcp_sb3.srcp.srcp"))

if TYPE_CHECKING:  # for type checkers and the API docs (griffe), which read no __getattr__
    from srcp_sb3.srcp.components.actors import ACTORS
    from srcp_sb3.srcp.components.basic_features import BASIC_FEATURES
    from srcp_sb3.srcp.components.encoder_objectives import ENCODER_OBJECTIVES
    from srcp_sb3.srcp.components.representations import REPRESENTATIONS
    from srcp_sb3.srcp.policies import CnnPolicy, MlpPolicy, SRCPPolicy
    from srcp_sb3.srcp.srcp import SRCP, NonFiniteLossError

__all__ = [
    "ACTORS",
    "BASIC_FEATURES",
    "ENCODER_OBJECTIVES",
    "REPRESENTATIONS",
    "SRCP",
    "CnnPolicy",
    "MlpPolicy",
    "NonFiniteLossError",
    "SRCPPolicy",
]


__getattr__, __dir__ = lazy_attributes(globals(), _LAZY, __all__)
