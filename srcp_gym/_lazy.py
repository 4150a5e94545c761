"""PEP 562 attributes for packages whose public names load on first use (they pull in torch or
dm_control, and `srcp --help` imports the packages). Here, not in srcp_sb3, so srcp_gym and
srcp_sb3 share it without srcp_gym importing srcp_sb3."""

from __future__ import annotations

import importlib
import sys
import types
from collections.abc import Callable
from typing import Any


class _LazyPackage(types.ModuleType):
    """A package with a public name of its submodule's name (``collect`` of ``collect.py``).
    Importing the submodule binds it to the package under that name, hiding the function
    (``from srcp_gym.datasets import collect`` then gave the module); the function is bound
    instead, as an eager ``from .collect import collect`` in the package would have done."""

    def __setattr__(self, name: str, value: Any) -> None:
        if isinstance(value, types.ModuleType) and \
                self.__dict__.get("_lazy_same_name", {}).get(name) == value.__name__:
            value = getattr(value, name)
        super().__setattr__(name, value)


def lazy_attributes(namespace: dict[str, Any], lazy: dict[str, str], public: list[str]
                    ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The module's ``__getattr__`` and ``__dir__``: ``lazy`` maps a name to its module."""
    same = {n: m for n, m in lazy.items() if m.rsplit(".", 1)[-1] == n}
    if same:
        namespace["_lazy_same_name"] = same
        sys.modules[namespace["__name__"]].__class__ = _LazyPackage
    def __getattr__(name: str) -> Any:
        if name not in lazy:
            raise AttributeError(f"module {namespace['__name__']!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(lazy[name]), name)
        namespace[name] = value  # once: later lookups skip __getattr__
        return value

    def __dir__() -> list[str]:
        return sorted({*namespace, *public})

    return __getattr__, __dir__
