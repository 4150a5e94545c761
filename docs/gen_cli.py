"""The CLI reference page, generated from ``srcp_sb3.cli.build_parser`` at build time.

``mkdocs.yml`` names this file as a hook: the ``<!-- cli-reference -->`` marker of
``docs/cli.md`` is replaced by every subcommand's ``--help``, so the page cannot drift from
the parsers. ``python docs/gen_cli.py`` prints the generated Markdown.
"""

from __future__ import annotations

import argparse
import os

MARKER = "<!-- cli-reference -->"


def _subcommands(parser: argparse.ArgumentParser, prefix: str):
    """``(name, help, parser)`` of every subcommand below ``parser``, depth first."""
    for action in parser._actions:
        if not isinstance(action, argparse._SubParsersAction):
            continue
        helps = {a.dest: a.help for a in action._choices_actions}
        for name, sub in action.choices.items():
            full = f"{prefix} {name}"
            yield full, helps.get(name) or "", sub
            yield from _subcommands(sub, full)


def _help_text(parser: argparse.ArgumentParser) -> str:
    # A fixed width, so the page is the same whatever terminal builds it.
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "100"
    try:
        return parser.format_help().rstrip()
    finally:
        if old is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = old


def cli_markdown() -> str:
    """Markdown of ``srcp --help`` and of every subcommand's ``--help``."""
    from srcp_sb3.cli import build_parser

    parser = build_parser()
    subs = list(_subcommands(parser, parser.prog))
    lines = ["| command | what it does |", "| --- | --- |"]
    for name, text, _ in subs:
        anchor = name.replace(" ", "-")
        lines.append(f"| [`{name}`](#{anchor}) | {text} |")
    lines += ["", f"## `{parser.prog}` {{#{parser.prog}}}", "", "```text", _help_text(parser),
              "```", ""]
    for name, text, sub in subs:
        anchor = name.replace(" ", "-")
        level = "#" * (1 + name.count(" "))
        lines += [f"{level} `{name}` {{#{anchor}}}", "", text[:1].upper() + text[1:] + ".", "",
                  "```text", _help_text(sub), "```", ""]
    return "\n".join(lines)


def on_page_markdown(markdown: str, page, config, files) -> str:
    """mkdocs hook: fill the marker of the CLI page."""
    if MARKER not in markdown:
        return markdown
    return markdown.replace(MARKER, cli_markdown())


if __name__ == "__main__":
    print(cli_markdown())
