"""PEP 562 attributes for packages whose public names load on first use (they pull in torch or
dm_control, and `srcp --help` imports the packages). Here, not in srcp_sb3, so srcp_gym and
srcp_sb3 share it without srcp_gym importing srcp_sb3."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any


def lazy_attributes(namespace: dict[str, Any], lazy: dict[str, str], public: list[str]
                    ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The module's ``__getattr__`` and ``__dir__``: ``lazy`` maps a name to its module."""
    def __getattr__(name: str) -> Any:
        if name not in lazy:
            raise AttributeError(f"module {namespace['__name__']!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(lazy[name]), name)
        namespace[name] = value  # once: later lookups skip __getattr__
        return value

    def __dir__() -> list[str]:
        return sorted({*namespace, *public})

    return __getattr__, __dir__
