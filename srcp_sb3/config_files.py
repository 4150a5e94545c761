"""Reading a flag-value file (JSON or TOML) into a dict: `srcp --config` and sweep files."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any


def load_config_file(path: str | Path) -> dict[str, Any]:
    """The table a ``.json`` or ``.toml`` file holds; every failure is a one-line error."""
    p = Path(path)
    if p.suffix not in (".json", ".toml"):
        raise ValueError(f"Config file {path}: use a .json or .toml file (got {p.suffix!r}).")
    if not p.is_file():
        raise FileNotFoundError(f"Config file {path} does not exist.")
    try:
        if p.suffix == ".toml":
            import tomllib

            data = tomllib.loads(p.read_text())
        else:
            data = json.loads(p.read_text())
    except ValueError as exc:  # JSONDecodeError and TOMLDecodeError are ValueErrors
        raise ValueError(f"Config file {path} is not valid {p.suffix[1:].upper()}: {exc}") \
            from exc
    if not isinstance(data, dict):
        raise ValueError(f"Config file {path} must hold a table of flag values.")
    return data


__all__ = ["load_config_file"]
