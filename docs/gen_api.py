"""The table of every ``SRCP`` keyword, generated from the signature and the component
configs at build time.

``mkdocs.yml`` names this file as a hook: the ``<!-- srcp-keywords -->`` marker of
``docs/api/srcp_sb3.md`` is replaced by one row per keyword (its default as a value, the
component config that holds it, its meaning: the config field's ``#:`` comment, or the
``:param:`` line of the class docstring). Read from the code, so it cannot drift.
``python docs/gen_api.py`` prints the table.
"""

from __future__ import annotations

import dataclasses
import inspect
import re

MARKER = "<!-- srcp-keywords -->"


def field_comments(cls: type) -> dict[str, str]:
    """``{field: its #: comment}``; a field right under another without one shares it."""
    out: dict[str, str] = {}
    comment: list[str] = []
    last = ""
    for line in inspect.getsource(cls).splitlines():
        text = line.strip()
        if text.startswith("#:"):
            comment.append(text[2:].strip())
            continue
        match = re.match(r"(\w+)\s*:[^=]+=", text)
        if match and match[1] in {f.name for f in dataclasses.fields(cls)}:
            last = " ".join(comment) if comment else last
            out[match[1]] = last
        comment = []
    return out


def param_lines(doc: str) -> dict[str, str]:
    """``{name: text}`` of the ``:param a, b: text`` entries of a sphinx docstring."""
    out: dict[str, str] = {}
    for match in re.finditer(r":param ([^:]+): (.*?)(?=\n\s*:param |\Z)", doc, re.S):
        text = " ".join(match[2].split())
        for name in match[1].split(","):
            if "..." not in name:
                out[name.strip()] = text
    return out


def resolved_defaults() -> dict[str, str]:
    """What a keyword whose default is a sentinel resolves to."""
    from srcp_sb3.common.skills import REWARD_QUANTILE

    return {"reward_quantile": f"`{REWARD_QUANTILE}` for the SRCP variants, `None` for the "
                               "authors' pure baselines (HILP, FB, SF-\\*, HILP-TACO)",
            "encoder_trunk": "`True` for the SRCP variants, `False` for the authors' pure "
                             "baselines"}


def keyword_rows() -> list[tuple[str, str, str, str]]:
    """``(keyword, default, component, meaning)`` of every public ``SRCP`` keyword."""
    from srcp_sb3 import SRCP
    from srcp_sb3.srcp.components.spec import _CONFIG_FIELDS, SETTINGS, SWITCHES
    from srcp_sb3.srcp.skills import _DEFAULT

    comments = {name: text for cls in _CONFIG_FIELDS.values()
                for name, text in field_comments(cls).items()}
    params = param_lines(inspect.getdoc(SRCP) or "")
    resolved = resolved_defaults()
    rows = []
    for name, p in inspect.signature(SRCP.__init__).parameters.items():
        if name == "self" or name.startswith("_"):
            continue
        if p.default is inspect.Parameter.empty:
            default = "required"
        elif p.default is _DEFAULT or name in resolved:
            default = resolved[name]
        else:
            default = f"`{p.default!r}`"
        where = SETTINGS.get(name)
        component = (f"`{_CONFIG_FIELDS[where].__name__}`" if where
                     else "`ComponentSpec`" if name in SWITCHES else "`SRCP`")
        meaning = comments.get(name) if where else params.get(name, "")
        # Sphinx roles (:class:`~.x.Y`) read as code in Markdown.
        meaning = re.sub(r":\w+:`~?\.?([^`]+)`", lambda m: f"`{m[1].split('.')[-1]}`",
                         meaning or "")
        rows.append((name, default, component, meaning.replace("|", "\\|")))
    return rows


def keywords_markdown() -> str:
    lines = ["| keyword | default | held by | meaning |", "| --- | --- | --- | --- |"]
    lines += [f"| `{k}` | {d} | {c} | {m} |" for k, d, c, m in keyword_rows()]
    return "\n".join(lines)


def on_page_markdown(markdown: str, page, config, files) -> str:  # mkdocs hook
    if MARKER in markdown:
        markdown = markdown.replace(MARKER, keywords_markdown())
    return markdown


if __name__ == "__main__":
    print(keywords_markdown())
