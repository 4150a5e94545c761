"""``--config FILE``: a JSON/TOML file of flag values, as defaults the command line overrides."""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from typing import Any

from ..config_files import load_config_file

CONFIG_HELP = "JSON/TOML file of flag values (flags override it)"


class Many(argparse.Action):
    """A flag of several values that a repeated flag adds to: ``--run a --run b`` is
    ``--run a b`` (argparse's ``nargs="+"`` keeps only the last), and the first use replaces
    the default instead of extending it (argparse's ``extend`` keeps the default)."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: Any) -> None:
        kwargs.setdefault("nargs", "+")
        super().__init__(option_strings, dest, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        items = getattr(namespace, self.dest, None)
        first = items is None or items is self.default
        setattr(namespace, self.dest, list(values) if first else [*items, *values])


def add_config_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default=None, help=CONFIG_HELP)


def apply_config(parser: argparse.ArgumentParser, command: argparse.ArgumentParser,
                 args: argparse.Namespace, argv: Sequence[str]) -> argparse.Namespace:
    """``argv`` parsed again with ``args.config``'s values as the defaults of ``command``, the
    subparser that holds the flags; a key no flag has is a usage error (exit 2)."""
    values = {k.replace("-", "_"): v for k, v in load_config_file(args.config).items()}
    unknown = set(values) - set(vars(args))
    if unknown:
        parser.error(f"unknown keys in {args.config}: {sorted(unknown)}")
    # argparse checks a default only when it is a string: each value is checked here, as
    # its flag would be, naming the key (`{"seed": true}` was taken as seed 1).
    actions = {a.dest: a for a in command._actions}  # argparse has no public list
    values = {k: _checked(actions.get(k), k, v, args.config) for k, v in values.items()}
    # A repeatable flag (`--run`) would add to the file's list: take each flag the command
    # line gives from a parse whose defaults for the file's keys are None.
    command.set_defaults(**dict.fromkeys(values))
    given = {k: v for k, v in vars(parser.parse_args(argv)).items()
             if k in values and v is not None}
    command.set_defaults(**values)
    return argparse.Namespace(**{**vars(parser.parse_args(argv)), **given})


_KINDS = {int: "an integer", float: "a number"}


def _checked(action: argparse.Action | None, key: str, value: Any, path: str) -> Any:
    """``value`` converted as its flag's ``type`` would convert its text, and within its
    ``choices``; else a ValueError naming ``key`` and the file."""
    if action is None or value is None:
        return value
    if action.nargs == 0:  # store_true and the like
        if not isinstance(value, bool):
            raise ValueError(f"{path}: {key} must be true or false, got {value!r}.")
        return value
    many = action.nargs in ("*", "+") or isinstance(action, argparse._AppendAction)
    items = value if many and isinstance(value, list) else [value]
    out = [_one(action, key, item, path) for item in items]
    return out if many and isinstance(value, list) else out[0]


def _one(action: argparse.Action, key: str, value: Any, path: str) -> Any:
    if action.type is not None:
        text = value if isinstance(value, str) else \
            json.dumps(value) if isinstance(value, list | dict) else str(value)
        try:
            value = action.type(text)
        except argparse.ArgumentTypeError as exc:  # its own message says what it takes
            raise ValueError(f"{path}: {key} {exc}.") from None
        except (ValueError, TypeError):
            what = _KINDS.get(action.type, f"a value {getattr(action.type, '__name__', '')} "
                                           "takes")
            raise ValueError(f"{path}: {key} must be {what}, got {value!r}.") from None
    if action.choices is not None and value not in action.choices:
        raise ValueError(f"{path}: {key} must be one of {sorted(action.choices)}, got "
                         f"{value!r}.")
    return value
