"""What every component shares: the loss record, the name registries and the range check
of numeric settings."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any, Generic, TypeVar

import torch
from torch import Tensor

T = TypeVar("T")


@dataclass(frozen=True)
class Range:
    """The values a numeric setting may take: an (integer) number within ``low``/``high``,
    each bound included unless ``open``."""

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    integer: bool = False

    def text(self) -> str:
        kind = "an integer" if self.integer else "a number"
        if self.low is not None and self.high is not None:
            return (f"{kind} with {self.low:g} {'<' if self.low_open else '≤'} x "
                    f"{'<' if self.high_open else '≤'} {self.high:g}")
        if self.low is not None:
            return f"{kind} {'>' if self.low_open else '≥'} {self.low:g}"
        if self.high is not None:
            return f"{kind} {'<' if self.high_open else '≤'} {self.high:g}"
        return f"{kind} (finite)"

    def check(self, name: str, value: Any) -> None:
        """A ValueError naming ``name`` and this range unless ``value`` is in it."""
        number = isinstance(value, int | float) and not isinstance(value, bool) and \
            math.isfinite(value) and (not self.integer or float(value).is_integer())
        ok = number and not (
            self.low is not None and (value <= self.low if self.low_open else value < self.low)
            or self.high is not None and (value >= self.high if self.high_open
                                          else value > self.high))
        if not ok:
            raise ValueError(f"{name} must be {self.text()}, got {value!r}.")


#: Shared ranges.
UNIT = Range(0.0, 1.0)
DISCOUNT = Range(0.0, 1.0, low_open=True, high_open=True)
RATE = Range(0.0, 1.0, low_open=True)
NON_NEGATIVE = Range(0.0)
POSITIVE = Range(0.0, low_open=True)
FINITE = Range()
COUNT = Range(1, integer=True)


def check_config(config: Any, ranges: dict[str, Range]) -> None:
    """Every field of a settings dataclass in range (``ranges``) or a bool where its default
    is one: the one check of each setting, where it is set."""
    for f in fields(config):
        value = getattr(config, f.name)
        if f.name in ranges:
            ranges[f.name].check(f.name, value)
        elif isinstance(f.default, bool) and not isinstance(value, bool):
            raise ValueError(f"{f.name} must be true or false, got {value!r}.")


@dataclass(frozen=True)
class Loss:
    """A component's loss: ``total`` (with grad) and diagnostics ``logs`` (detached)."""

    total: Tensor
    logs: dict[str, Tensor] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "logs", {k: v.detach() for k, v in self.logs.items()})


@dataclass
class TrainStep:
    """What one gradient step's components read: the tensor batch, its augmented views
    (raw observations), their encodings ``h`` (with encoder gradient where trained), the
    training skills z, the transitions' discount and a' = π(s', z) for the SR targets."""

    batch: dict[str, Tensor]
    generator: torch.Generator | None = None
    discount: Tensor | None = None
    views: dict[str, Tensor] = field(default_factory=dict)
    h: dict[str, Tensor] = field(default_factory=dict)
    z: Tensor | None = None
    next_action: Tensor | None = None
    #: A fresh random view of a raw observation batch (DrQ shift for pixels).
    augment: Callable[[Tensor], Tensor] = lambda x: x

    @property
    def action(self) -> Tensor:
        return self.batch["action"]


class Registry(Generic[T]):
    """Component classes by name; unknown or duplicate names fail, listing the choices."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._entries: dict[str, T] = {}

    def register(self, name: str) -> Callable[[T], T]:
        def add(cls: T) -> T:
            if name in self._entries:
                raise ValueError(f"{self.kind} {name!r} is registered twice")
            self._entries[name] = cls
            return cls

        return add

    def get(self, name: str) -> T:
        try:
            return self._entries[name]
        except (KeyError, TypeError):
            raise ValueError(f"Unknown {self.kind} {name!r}; valid: {list(self._entries)}.") \
                from None

    def check(self, name: str) -> None:
        self.get(name)

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def names(self) -> tuple[str, ...]:
        return tuple(self._entries)
