"""URLB's unsupervised exploration agents as online SB3 algorithms (reward-free, on states).

``EXPLORATION_AGENTS`` maps ExORL's dataset names to the classes; classes are imported on
first use, so importing this package is cheap. ``AGENT_NAMES`` is the one list of these agents:
this package is srcp_gym's online collector (entry point group ``srcp_gym.online_collectors``),
which is how ``srcp collect`` finds them and :func:`collect_online`.
"""

from __future__ import annotations

import importlib
from typing import Any

_CLASSES = {"rnd": ("rnd", "RND"), "apt": ("apt", "APT"), "proto": ("proto", "Proto"),
            "aps": ("aps", "APS"), "icm": ("icm", "ICM"), "diayn": ("diayn", "DIAYN"),
            "smm": ("smm", "SMM"), "disagreement": ("disagreement", "Disagreement")}
AGENT_NAMES = tuple(_CLASSES)

__all__ = ["AGENT_NAMES", "APS", "APT", "DIAYN", "EXPLORATION_AGENTS", "ICM", "RND", "SMM",
           "Disagreement", "ExplorationAlgorithm", "ExplorationPolicy", "Proto",
           "collect_online", "get_agent"]


def collect_online(*args, **kwargs):
    """:func:`srcp_sb3.exploration.collect.collect_online` (its module is imported on first
    use: it imports SB3's training loop)."""
    from .collect import collect_online as collect

    return collect(*args, **kwargs)


def get_agent(name: str) -> type:
    """The exploration algorithm class called ``name`` (one of ``AGENT_NAMES``)."""
    if name not in _CLASSES:
        raise ValueError(f"Unknown exploration agent {name!r}; choices are {list(AGENT_NAMES)}.")
    module, attr = _CLASSES[name]
    return getattr(importlib.import_module(f"{__name__}.{module}"), attr)


def __getattr__(name: str) -> Any:
    if name == "EXPLORATION_AGENTS":
        return {key: get_agent(key) for key in AGENT_NAMES}
    for key, (_module, attr) in _CLASSES.items():
        if attr == name:
            return get_agent(key)
    if name in ("ExplorationAlgorithm", "ExplorationPolicy"):
        return getattr(importlib.import_module(f"{__name__}.common"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
