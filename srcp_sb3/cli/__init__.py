"""The `srcp` command line (`python -m srcp_sb3` too): one module per subcommand, each with
its ``add_parser`` beside its handler.

Every subcommand takes `--config FILE` (JSON or TOML; keys are the flag names with
underscores); flags given on the command line override it.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import warnings
from collections.abc import Iterator, Sequence

from ..constants import RunInUseError
from . import analyze, demo, envs, pretrain, report, saliency, sweep, video
from . import eval as evaluate
from .config import add_config_flag, apply_config
from .eval import DISTRACTIONS
from .pretrain import run_config as _run_config  # noqa: F401  (its old name, still imported)


def _build() -> tuple[argparse.ArgumentParser, dict[str, argparse.ArgumentParser]]:
    """The parser, and the parser holding each command's flags (``"analyze probe"`` for an
    analysis) by command: ``--config`` sets that parser's defaults."""
    parser = argparse.ArgumentParser(
        prog="srcp",
        description="SRCP: visual zero-shot RL. Collect and render datasets, pretrain SRCP or a "
        "baseline, evaluate zero-shot, and report with tables and pictures.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    from srcp_gym.datasets.cli import add_subcommands

    add_subcommands(sub)  # collect, render, download, export-minari, import-minari
    for module in (pretrain, evaluate, report, saliency, video):
        module.add_parser(sub)
    analyses = analyze.add_parser(sub)
    for module in (sweep, envs, demo):
        module.add_parser(sub)
    # `choices` (public on every argparse action) maps each subcommand to its parser.
    commands = {name: p for name, p in sub.choices.items() if name != "analyze"}
    commands.update(analyses)
    for p in commands.values():
        add_config_flag(p)
    return parser, commands


def build_parser() -> argparse.ArgumentParser:
    """The `srcp` argument parser (every subcommand's flags and help)."""
    return _build()[0]


def _write_hint(args: argparse.Namespace) -> str:
    """Where this command can write instead: only flags it has (eval has no --out)."""
    flags = [flag for flag, dest in (("--out DIR", "out"), ("--pixels-dir DIR", "pixels_dir"),
                                     ("--root DIR", "root")) if hasattr(args, dest)]
    if flags:
        return f"Choose a folder you can write to: {' or '.join(flags)}."
    return ("It writes into the run folder it reads (--run): make that folder writable, or "
            "copy the run somewhere you can write and pass that.")


@contextlib.contextmanager
def _one_line_warnings(command: str) -> Iterator[None]:
    """Warnings as ``srcp CMD: warning: ...`` lines, without the library's file and source
    line that Python's default format adds (they mean nothing to a command-line user). Only
    the format changes: a caller recording warnings (``pytest.warns``) still gets them."""

    def one_line(message, category, filename, lineno, line=None) -> str:
        kind = "" if category is UserWarning else f" ({category.__name__})"
        return f"srcp {command}: warning{kind}: {message}\n"

    default, warnings.formatwarning = warnings.formatwarning, one_line
    try:
        yield
    finally:  # Python's format again for whoever calls main() in-process
        warnings.formatwarning = default


def main(argv: Sequence[str] | None = None) -> int:
    parser, commands = _build()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        with _one_line_warnings(args.command):
            if args.config:
                name = f"analyze {args.analysis}" if args.command == "analyze" else args.command
                args = apply_config(parser, commands[name], args, argv)
            return int(args.func(args) or 0)
    except PermissionError as exc:
        print(f"srcp {args.command}: error: cannot write {exc.filename or ''} ({exc.strerror}). "
              f"{_write_hint(args)}", file=sys.stderr)
        return 1
    except (ValueError, FileNotFoundError, FileExistsError, ImportError, TypeError,
            FloatingPointError, RunInUseError) as exc:  # FloatingPointError: a NaN loss
        print(f"srcp {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # every long command keeps its work; say how to go on
        hint = "add --resume to continue" if args.command == "pretrain" else \
            "rerun the same command to continue"
        print(f"srcp {args.command}: interrupted; {hint}.", file=sys.stderr)
        return 130


__all__ = ["DISTRACTIONS", "build_parser", "main"]
