"""The five ExORL/URLB domains."""

from __future__ import annotations

import functools
import hashlib

from ..rendering import load_gl_backend

load_gl_backend()  # before the domain modules import dm_control

from .base import Domain  # noqa: E402
from .cheetah import Cheetah  # noqa: E402
from .jaco import Jaco  # noqa: E402
from .point_mass_maze import PointMassMaze  # noqa: E402
from .quadruped import Quadruped  # noqa: E402
from .walker import Walker  # noqa: E402

# In the order of srcp_gym.domain_specs.SPECS (a test checks it).
DOMAINS: dict[str, type[Domain]] = {
    d.name: d for d in (Walker, Quadruped, Cheetah, Jaco, PointMassMaze)
}


def get_domain_class(name: str) -> type[Domain]:
    try:
        return DOMAINS[name]
    except KeyError:
        raise ValueError(f"Unknown domain {name!r}; valid domains are {list(DOMAINS)}.") from None


def make_domain(name: str, task: str | None = None) -> Domain:
    cls = get_domain_class(name)
    return cls(task or cls.tasks[0])


@functools.cache
def model_hash(name: str, task: str | None = None) -> str:
    """SHA-256 (16 hex digits) of the MJCF XML and asset bytes ``make_domain(name, task)``
    compiles: the same on every machine with the same model, and changed by any edit of it."""
    cls = get_domain_class(name)
    xml, assets = cls.model_source(task or cls.tasks[0])
    digest = hashlib.sha256()
    # Length-prefixed parts, so no two different sources hash the same byte stream.
    for part in (xml, *(x for key in sorted(assets) for x in (key, assets[key]))):
        data = part.encode() if isinstance(part, str) else bytes(part)
        digest.update(len(data).to_bytes(8, "little") + data)
    return digest.hexdigest()[:16]


__all__ = ["DOMAINS", "Domain", "get_domain_class", "make_domain", "model_hash"]
