"""The keyword table of the API page (docs/gen_api.py) against the component configs: every
keyword has a row, and each component setting's default is its config field's, as a value."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def gen_api():
    sys.path.insert(0, str(ROOT / "docs"))
    try:
        import gen_api
    finally:
        sys.path.pop(0)
    return gen_api


def test_the_keyword_table_matches_the_configs():
    import inspect

    from srcp_sb3 import SRCP
    from srcp_sb3.srcp.components.spec import _CONFIG_FIELDS, SETTINGS

    rows = {k: (d, c, m) for k, d, c, m in gen_api().keyword_rows()}
    public = [n for n in inspect.signature(SRCP.__init__).parameters
              if n != "self" and not n.startswith("_")]
    assert list(rows) == public
    for cls in _CONFIG_FIELDS.values():
        for f in dataclasses.fields(cls):
            default, held_by, meaning = rows[f.name]
            assert default == f"`{f.default!r}`", f.name
            assert held_by == f"`{cls.__name__}`" and SETTINGS[f.name], f.name
            assert meaning, f"{f.name} has no #: comment on its config field"
    for name, (default, _, meaning) in rows.items():
        assert meaning, f"{name} has no :param: line"
        assert "object at 0x" not in default, (name, default)  # a sentinel, unresolved
    assert rows["reward_quantile"][0].startswith("`0.9` for the SRCP variants")


def test_the_api_page_has_the_table_and_the_methods():
    page = (ROOT / "docs" / "api" / "srcp_sb3.md").read_text()
    assert gen_api().MARKER in page
    for name in ("infer_skill", "set_skill", "save", "learn", "predict", "load"):
        assert name in page
    assert "docs/gen_api.py" in (ROOT / "mkdocs.yml").read_text()
    table = gen_api().keywords_markdown()
    assert table.count("\n") == len(gen_api().keyword_rows()) + 1
