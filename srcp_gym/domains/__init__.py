"""The five ExORL/URLB domains."""

from __future__ import annotations

from .base import Domain
from .cheetah import Cheetah
from .jaco import Jaco
from .point_mass_maze import PointMassMaze
from .quadruped import Quadruped
from .walker import Walker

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


__all__ = ["DOMAINS", "Domain", "get_domain_class", "make_domain"]
