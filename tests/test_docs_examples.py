"""Every ```python block of the README and the Getting-started, Environments, Datasets and
Agent pages runs, so the examples cannot rot.

The blocks of one page run in order as one script (later blocks use what earlier ones made),
in a fresh folder with ``$SRCP_DATA`` inside it. The examples are written at toy sizes. A
block preceded by ``<!-- skip: reason -->`` is not run; few are. Needs no docs extra.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = ["README.md", "docs/getting-started.md", "docs/environments.md", "docs/datasets.md",
         "docs/agent.md"]
SKIP = re.compile(r"^<!--\s*skip:\s*(\S.*?)\s*-->$")
# Pages whose examples must print this and warn of nothing: what a first run shows.
QUIET = {"README.md": "skill for walk: 50 numbers, norm 7.07"}


def page_text(page: str) -> str:
    """The page as the site shows it: ``<!-- include: ... -->`` expanded (the docs hook)."""
    sys.path.insert(0, str(ROOT / "docs"))
    try:
        import md_hooks
    finally:
        sys.path.pop(0)
    return md_hooks.include((ROOT / page).read_text(), ROOT)
MAX_SKIPS = 3  # per page: a skipped block is an example nobody checks


def python_blocks(text: str) -> list[tuple[int, str, str | None]]:
    """``(line, code, skip reason or None)`` of every ```python block of a Markdown text."""
    blocks, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        if lines[i].strip() == "```python":
            start, i = i + 1, i + 1
            while lines[i].strip() != "```":
                i += 1
            previous = next((s.strip() for s in reversed(lines[:start - 1]) if s.strip()), "")
            match = SKIP.match(previous)
            blocks.append((start + 1, "\n".join(lines[start:i]), match and match.group(1)))
        i += 1
    return blocks


def test_block_extraction():
    text = "a\n```python\nx = 1\n```\n<!-- skip: needs a GPU -->\n\n```python\ny\n```\n"
    assert python_blocks(text) == [(3, "x = 1", None), (8, "y", "needs a GPU")]


@pytest.mark.parametrize("page", PAGES)
def test_page_examples_run(page, tmp_path):
    blocks = python_blocks(page_text(page))
    run = [(line, code) for line, code, skip in blocks if skip is None]
    assert run, f"{page} has no runnable python block"
    assert len(blocks) - len(run) <= MAX_SKIPS, f"{page} skips too many blocks"
    # Each block is marked with its page line, so a failure names the line to fix. A block
    # with a __main__ guard runs as a script of its own: forkserver workers import the main
    # script again, and would rerun every earlier block.
    scripts: list[list[tuple[int, str]]] = [[]]
    for line, code in run:
        if "__name__ == \"__main__\"" in code:
            scripts += [[(line, code)], []]
        else:
            scripts[-1].append((line, code))
    env = dict(os.environ, SRCP_DATA=str(tmp_path / "data"), MUJOCO_GL="egl",
               OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT))
    for i, part in enumerate(s for s in scripts if s):
        path = tmp_path / f"page_examples_{i}.py"
        path.write_text("\n".join(f"# --- {page}:{line}\n{code}\n" for line, code in part))
        proc = subprocess.run([sys.executable, str(path)], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, f"{page}:\n{proc.stdout[-3000:]}\n{proc.stderr[-5000:]}"
        if page in QUIET:
            assert QUIET[page] in proc.stdout, proc.stdout
            assert "Warning" not in proc.stderr, proc.stderr[-3000:]


def test_cli_reference_covers_every_subcommand():
    sys.path.insert(0, str(ROOT / "docs"))
    try:
        import gen_cli
    finally:
        sys.path.pop(0)
    from srcp_sb3.cli import build_parser

    markdown = gen_cli.cli_markdown()
    names = [name for name, _, _ in gen_cli._subcommands(build_parser(), "srcp")]
    assert {"srcp pretrain", "srcp eval", "srcp analyze probe", "srcp envs"} <= set(names)
    for name in names:
        assert f"usage: {name}" in markdown
    page = (ROOT / "docs" / "cli.md").read_text()
    assert gen_cli.MARKER in page
