"""Every file a docstring, comment or page names is one a reader has: in the repository (a
clone holds the docs; the wheel holds the packages). A name outside the tree (a design file
beside the clone) sends the reader nowhere."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TOP = ("srcp_gym", "srcp_sb3", "docs", "benchmarks", "tests")
# A path or name ending in .md/.py, not inside a URL or a longer path.
NAME = re.compile(r"(?<![\w/.:-])((?:\.\./)*(?:[\w.-]+/)*[\w-][\w.-]*\.(?:md|py))(?![\w/])")


def tracked() -> list[Path]:
    out = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"],
                         cwd=ROOT, capture_output=True, text=True, check=True).stdout
    return [ROOT / p for p in out.split()]


def checked(name: str, line: str) -> bool:
    """Which names are references to check: a path from the repository's top (or a relative
    one), an upper-case page name (``README.md``), or a page a Markdown link points to.
    A bare ``x.py`` is often the authors' file (``sf.py``) and a bare ``x.md`` an output
    (``report.md``), so those are left alone."""
    first = name.split("/")[0]
    return (first == ".." or first in TOP or re.fullmatch(r"[A-Z][A-Z_]*\.md", name) is not None
            or f"]({name}" in line)


def test_every_named_file_exists():
    files = tracked()
    names = {p.name for p in files}
    missing = []
    for path in files:
        if path.suffix not in (".py", ".md") or not path.is_file():
            continue
        for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            for name in NAME.findall(line):
                if not checked(name, line):
                    continue
                # Relative to the file (a page's link) or to the top (a docstring's path),
                # and inside the tree: a path that leaves the clone is no reader's.
                found = any(p.exists() and ROOT in p.parents for p in (
                    (path.parent / name).resolve(), (ROOT / name).resolve()))
                found = found or ("/" not in name and name in names)
                if not found:
                    missing.append(f"{path.relative_to(ROOT)}:{n}: {name}")
    assert not missing, "names of files the repository lacks:\n" + "\n".join(missing)
