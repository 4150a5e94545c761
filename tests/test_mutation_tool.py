"""`make mutation` counts a mutation as caught only when a test fails on it."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from mutation import Mutation, run_one, verdict  # noqa: E402


def test_only_a_failing_test_catches():
    assert verdict(1) == "caught"
    assert verdict(0) == "SURVIVED"
    for code in (2, 3, 4, 5):  # interrupted, internal, usage/collection error, no tests
        assert verdict(code).startswith("invalid")
    assert verdict(None) == "invalid (timeout)"


def _tree(tmp_path: Path, test_body: str) -> Path:
    (tmp_path / "lib.py").write_text("def f():\n    return 1\n")
    (tmp_path / "test_lib.py").write_text(f"from lib import f\n\n\ndef test_f():\n{test_body}\n")
    return tmp_path


def test_a_row_is_run_clean_first_and_stale_rows_are_reported(tmp_path):
    work = _tree(tmp_path, "    assert f() == 1")
    m = Mutation("f returns 2", "lib.py", "return 1", "return 2", "test_lib.py")
    baseline: dict = {}
    assert run_one(m, work, sys.executable, 60, ["test_lib.py"], baseline)[0] == "caught"
    assert (work / "lib.py").read_text() == "def f():\n    return 1\n"  # restored
    assert baseline == {("test_lib.py",): 0}
    gone = m._replace(old="return 3")
    assert run_one(gone, work, sys.executable, 60, ["test_lib.py"], baseline)[0] == "stale"


def test_a_selection_that_fails_clean_makes_its_rows_invalid(tmp_path):
    work = _tree(tmp_path, "    assert f() == 5")  # fails before any mutation
    m = Mutation("f returns 2", "lib.py", "return 1", "return 2", "test_lib.py")
    status, _ = run_one(m, work, sys.executable, 60, ["test_lib.py"], {})
    assert status.startswith("invalid (fails clean")
    missing = run_one(m, work, sys.executable, 60, ["no_such_test.py"], {})[0]
    assert missing.startswith("invalid")  # a collection error is no catch


def test_the_readme_states_the_score_of_the_current_list():
    """The README's `make mutation` score is of today's list: its N is the row count."""
    import re

    from mutation import MUTATIONS

    readme = (Path(__file__).parents[1] / "README.md").read_text()
    found = re.search(r"`make mutation`[^\n]*\n?[^\n]*?(\d+)/(\d+) caught", readme)
    assert found, "the README states the score of a full `make mutation` run as K/N caught"
    caught, rows = map(int, found.groups())
    assert rows == len(MUTATIONS), "rerun `make mutation` and state the score of this list"
    assert caught / rows >= 0.95
