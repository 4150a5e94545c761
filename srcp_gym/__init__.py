"""srcp_gym: the pixel ExORL/URLB tasks of the SRCP paper as Gymnasium environments."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ._lazy import lazy_attributes
from .rendering import ensure_gl_backend

# Only the variable: dm_control (and its GL check) loads with the first domain, see
# srcp_gym.domains; the variable must be set before anything imports dm_control.
ensure_gl_backend()

from .distractions import DISTRACTIONS  # noqa: E402 - numpy only
from .registration import (  # noqa: E402 - registers from srcp_gym.domain_specs, no dm_control
    all_env_ids,
    distraction_env_id,
    env_id,
    register_envs,
)

register_envs()


def _preload_in_forkserver() -> None:
    """Make the ids resolvable in forkserver workers (SB3's SubprocVecEnv default)."""
    import multiprocessing
    import multiprocessing.forkserver as forkserver

    modules = list(getattr(forkserver._forkserver, "_preload_modules", ["__main__"]))
    if __name__ not in modules:
        multiprocessing.set_forkserver_preload([*modules, __name__])


_preload_in_forkserver()

try:  # the one version is pyproject.toml's, read from the installed distribution "srcp"
    from importlib.metadata import PackageNotFoundError, version

    __version__ = version("srcp")
except PackageNotFoundError:  # a source tree that is not installed
    __version__ = "unknown"

# Imported on first use (PEP 562): they load dm_control, and `srcp --help` imports this package.
_LAZY = {"DOMAINS": "srcp_gym.domains",
         "make_domain": "srcp_gym.domains", "SRCPEnv": "srcp_gym.env"}

if TYPE_CHECKING:  # for type checkers and the API docs (griffe), which read no __getattr__
    from .domains import DOMAINS, make_domain
    from .env import SRCPEnv

__all__ = ["DISTRACTIONS", "DOMAINS", "SRCPEnv", "all_env_ids", "distraction_env_id", "env_id",
           "make_domain", "register_envs", "__version__"]

__getattr__, __dir__ = lazy_attributes(globals(), _LAZY, __all__)
