"""``--config FILE``: a JSON/TOML file of flag values, as defaults the command line overrides."""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from ..config_files import load_config_file

CONFIG_HELP = "JSON/TOML file of flag values (flags override it)"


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
    # An append flag (`--run`) would add to the file's list: take each flag the command
    # line gives from a parse whose defaults for the file's keys are None.
    command.set_defaults(**dict.fromkeys(values))
    given = {k: v for k, v in vars(parser.parse_args(argv)).items()
             if k in values and v is not None}
    command.set_defaults(**values)
    return argparse.Namespace(**{**vars(parser.parse_args(argv)), **given})
