"""Stable-Baselines3 side of srcp: the SRCP agent and its baselines."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING

from srcp_gym._lazy import lazy_attributes

try:  # the one version is pyproject.toml's, read from the installed distribution "srcp"
    __version__ = version("srcp")
except PackageNotFoundError:  # a source tree that is not installed
    __version__ = "unknown"

# Imported on first use (PEP 562): they load torch, and `srcp --help` imports this package.
_LAZY = {"FB": "srcp_sb3.methods", "HILP": "srcp_sb3.methods", "METHODS": "srcp_sb3.methods",
         "SRCPFB": "srcp_sb3.methods", "SRCP": "srcp_sb3.srcp"}

if TYPE_CHECKING:  # for type checkers and the API docs (griffe), which read no __getattr__
    from srcp_sb3.methods import FB, HILP, METHODS, SRCPFB
    from srcp_sb3.srcp import SRCP

__all__ = ["FB", "HILP", "METHODS", "SRCP", "SRCPFB", "__version__"]


__getattr__, __dir__ = lazy_attributes(globals(), _LAZY, __all__)
