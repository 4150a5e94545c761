"""srcp_gym: the pixel ExORL/URLB tasks of the SRCP paper as Gymnasium environments."""

from .rendering import ensure_gl_backend, gl_help

ensure_gl_backend()  # before dm_control is imported anywhere
try:
    import dm_control.mujoco  # noqa: F401 - loads the GL backend
except (ImportError, AttributeError, RuntimeError) as _exc:
    raise RuntimeError(gl_help(_exc)) from _exc

from .distractions import DISTRACTIONS  # noqa: E402
from .domains import DOMAINS, make_domain  # noqa: E402
from .env import SRCPEnv  # noqa: E402
from .registration import (  # noqa: E402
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
__all__ = ["DISTRACTIONS", "DOMAINS", "SRCPEnv", "all_env_ids", "distraction_env_id", "env_id",
           "make_domain", "register_envs", "__version__"]
