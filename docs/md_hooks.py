"""mkdocs hook: GitHub-flavoured Markdown habits that Python-Markdown reads otherwise.

- ``<!-- include: PATH -->`` (or ``<!-- include: PATH:N: -->``, from line N, or
  ``<!-- include: PATH#NAME -->``, the lines between ``<!-- begin: NAME -->`` and
  ``<!-- end: NAME -->``) is replaced by that file of the repository, so a page can show a
  README that lives beside its code, or the README's example (one copy, tested); the
  pictures beside that file join the site next to the page, so its relative links work;
- a list that starts right under a paragraph line gets the blank line Python-Markdown needs
  (GitHub renders such lists; Python-Markdown would run them into the paragraph).
"""

from __future__ import annotations

import re
from pathlib import Path

INCLUDE = re.compile(r"^<!-- include: (?P<path>[^\s:#]+)(?::(?P<start>\d+):|#(?P<part>[\w-]+))?"
                     r" -->$", re.M)
LIST_ITEM = re.compile(r"^(?:[-*+]|\d+\.) ")


def include(markdown: str, root: Path) -> str:
    def replace(match: re.Match) -> str:
        lines = (root / match["path"]).read_text().splitlines()
        if match["part"]:
            begin = lines.index(f"<!-- begin: {match['part']} -->")
            return "\n".join(lines[begin + 1:lines.index(f"<!-- end: {match['part']} -->")])
        return "\n".join(lines[int(match["start"] or 1) - 1:])

    return INCLUDE.sub(replace, markdown)


def loosen_lists(markdown: str) -> str:
    """A blank line before a list item that follows a paragraph line (not inside a fence)."""
    out: list[str] = []
    fence = False
    for line in markdown.split("\n"):
        if line.lstrip().startswith(("```", "~~~")):
            fence = not fence
        if not fence and LIST_ITEM.match(line) and out:
            prev = out[-1]
            if prev.strip() and not LIST_ITEM.match(prev) and not prev.startswith(
                    (" ", "\t", "|", "#", "<!--", ">")):
                out.append("")
        out.append(line)
    return "\n".join(out)


PICTURES = (".png", ".gif", ".jpg", ".svg")


def on_files(files, config):
    """The pictures beside every included file, added next to the page that includes it."""
    from mkdocs.structure.files import File

    root = Path(config["config_file_path"]).parent
    docs = Path(config["docs_dir"])
    for page in docs.rglob("*.md"):
        for match in INCLUDE.finditer(page.read_text()):
            folder = (root / match["path"]).parent
            for picture in sorted(folder.iterdir()):
                uri = (page.parent.relative_to(docs) / picture.name).as_posix()
                if picture.suffix.lower() in PICTURES and files.get_file_from_path(uri) is None:
                    files.append(File.generated(config, uri, abs_src_path=str(picture)))
    return files


def on_page_markdown(markdown: str, page, config, files) -> str:
    root = Path(config["config_file_path"]).parent
    return loosen_lists(include(markdown, root))
