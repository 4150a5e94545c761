"""`srcp report` on results it must not pool or misread: shortened episodes, two domains,
non-finite returns, a result with no returns."""

from __future__ import annotations

import re

import pytest

from srcp_sb3.cli import main
from srcp_sb3.evaluation import ZeroShotResult


def result(path, domain="walker", seed=0, returns=None, steps=None, method="srcp"):
    r = ZeroShotResult(method, domain, "d", seed, "states", 10,
                       returns=returns if returns is not None else {"walk": [0.8]},
                       meta={"episode_steps": steps} if steps else {},
                       settings={"len": steps} if steps else {})
    return r.save(path)


def report(tmp_path, capsys, *files) -> tuple[int, str, str]:
    out = tmp_path / "rep"
    code = main(["report", *map(str, files), "--out", str(out)])
    text = (out / "report.md").read_text() if code == 0 else ""
    return code, text, capsys.readouterr().err


def test_shortened_episodes_are_scored_out_of_their_own_length(tmp_path, capsys):
    """--max-episode-steps 5 (meta.episode_steps 5), mean return 0.8: the IQM read 0.001
    (÷ 1000, the domain's length); it is 0.8 / 5 = 0.16, and the table says the length."""
    pytest.importorskip("rliable")
    a = result(tmp_path / "a.json", seed=0, steps=5, returns={"walk": [0.8]})
    b = result(tmp_path / "b.json", seed=1, steps=5, returns={"walk": [0.8]})
    code, text, _ = report(tmp_path, capsys, a, b)
    assert code == 0
    assert "Episode length: walker 5 steps." in text
    row = re.search(r"\| srcp \| 2 × 1 \| (\S+) ", text.split("## Aggregate metrics")[1])
    assert row.group(1) == "0.160"


def test_different_lengths_in_one_row_are_refused_in_one_line(tmp_path, capsys):
    short = result(tmp_path / "a.json", steps=5)
    full = result(tmp_path / "b.json", seed=1, method="hilp")
    code, _, err = report(tmp_path, capsys, short, full)
    assert code == 1
    assert "walker walk pools episodes of 5 and 1000 steps in one row" in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_two_domains_are_not_two_seeds_of_one_method(tmp_path, capsys):
    """A walker and a cheetah result of srcp were counted as n = 2 and aggregated together."""
    walker = result(tmp_path / "w.json", returns={"walk": [800.0]})
    walker1 = result(tmp_path / "w1.json", seed=1, returns={"walk": [700.0]})
    cheetah = result(tmp_path / "c.json", domain="cheetah", returns={"run": [500.0]})
    code, text, _ = report(tmp_path, capsys, walker, walker1, cheetah)
    assert code == 0
    assert "srcp on cheetah: n = 1, srcp on walker: n = 2" in text
    if "### walker" in text:  # rliable installed: one aggregate per domain
        assert "### cheetah" in text and "| srcp | 2 × 1 |" in text


def test_non_finite_returns_are_warned_about(tmp_path, capsys):
    bad = result(tmp_path / "a.json", returns={"walk": [float("nan")], "run": [1.0]})
    with pytest.warns(UserWarning, match="Not finite .*srcp walker walk"):
        code, text, _ = report(tmp_path, capsys, bad)
    assert code == 0 and "Not finite (NaN or infinite returns in the result files)" in text


def test_a_result_with_no_returns_is_an_error_not_an_empty_table(tmp_path, capsys):
    empty = result(tmp_path / "a.json", returns={})
    code, _, err = report(tmp_path, capsys, empty)
    assert code == 1 and "a.json holds no returns" in err
    assert not (tmp_path / "rep" / "report.md").exists()
