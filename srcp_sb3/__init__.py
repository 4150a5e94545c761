"""Stable-Baselines3 side of srcp: the SRCP agent and its baselines."""

from importlib.metadata import PackageNotFoundError, version

try:  # the one version is pyproject.toml's, read from the installed distribution "srcp"
    __version__ = version("srcp")
except PackageNotFoundError:  # a source tree that is not installed
    __version__ = "unknown"

from srcp_sb3.methods import FB, HILP, METHODS, SRCPFB  # noqa: E402
from srcp_sb3.srcp import SRCP  # noqa: E402

__all__ = ["FB", "HILP", "METHODS", "SRCP", "SRCPFB", "__version__"]
