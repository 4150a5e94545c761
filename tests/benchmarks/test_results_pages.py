"""The evidence campaign's files: pages rendered from committed units, and the queue."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(BENCH))

import campaign  # noqa: E402
import results  # noqa: E402


def test_pages_equal_their_rendering_from_the_committed_units():
    # A page edited by hand, or a unit committed without rendering, fails here.
    assert results.render_pages(check=True) == []


def _twin_unit(method: str, seed: int, ours: float, theirs: float) -> dict:
    tasks = ("flip", "run", "stand", "walk")
    return {"method": method, "seed": seed, "steps": 3000, "batch_size": 256, "width": 256,
            "eval_episodes": 5, "inference_transitions": 10000,
            "ours": {t: ours + i for i, t in enumerate(tasks)},
            "theirs": {t: theirs + i for i, t in enumerate(tasks)}}


@pytest.fixture
def results_dir(tmp_path, monkeypatch):
    """Units in a temporary folder; renderers draw no figures (they would land beside the
    real pages) unless a test sends them elsewhere with :func:`draw_into`."""
    monkeypatch.setattr(results, "RESULTS", tmp_path / "results")
    monkeypatch.setitem(results._DRAW, "on", False)
    return tmp_path / "results"


def draw_into(folder: Path, monkeypatch) -> None:
    """Renderers draw their figures under ``folder`` instead of the repository."""
    monkeypatch.setattr(results, "REPO", folder)
    monkeypatch.setitem(results._DRAW, "on", True)


def test_the_results_readme_names_every_benchmark_the_queue_writes():
    text = (BENCH / "results" / "README.md").read_text()
    benchmarks = {u.benchmark for u in campaign.all_units()}
    assert {b for b in benchmarks if f"| `{b}/` |" not in text} == set()


def test_unit_file_records_machine_commit_and_returns(results_dir):
    path = results.write_unit("twin_states", "fb_s0", _twin_unit("fb", 0, 90.0, 95.0))
    assert path == results_dir / "twin_states" / "fb_s0.json"
    record = json.loads(path.read_text())
    assert record["ours"]["flip"] == 90.0 and record["unit"] == "fb_s0"
    assert {"cpu", "torch_cpu_capability", "threads", "gpu", "date"} <= set(record["machine"])
    assert len(record["git"]["commit"]) == 40


def test_twin_table_gives_paired_difference_and_whether_its_ci_holds_zero(results_dir):
    # FB: ours 10 above theirs on every seed -> the paired CI excludes 0 (noisy sides do not
    # matter, the pairing removes the seed effect). SRCP: differences of both signs.
    for seed, base in enumerate([50.0, 80.0, 20.0]):
        results.write_unit("twin_states", f"fb_s{seed}", _twin_unit("fb", seed, base + 10, base))
        results.write_unit("twin_states", f"srcp_s{seed}",
                           _twin_unit("srcp", seed, base + (-5, 5, 1)[seed], base))
    text = results.render_twin_states()
    fb = next(line for line in text.splitlines() if line.startswith("| FB |"))
    srcp = next(line for line in text.splitlines() if line.startswith("| SRCP |"))
    assert "+10.0 [+10.0, +10.0]" in fb and fb.endswith("**no** |")
    assert "0, 1, 2" in fb
    assert srcp.endswith("| yes |")
    # Unpaired, FB's sides overlap: the mean of ours is inside the authors' interval's span.
    assert f"{np.mean([61.5, 91.5, 31.5]):.1f} [" in fb
    # Two seeds: a bootstrap "interval" would be their range, so none is given.
    for path in (results_dir / "twin_states").glob("*_s2.json"):
        path.unlink()
    fb = next(line for line in results.render_twin_states().splitlines()
              if line.startswith("| FB |"))
    assert "| +10.0 | n = 2: no interval yet |" in fb


def test_render_fills_marked_blocks_and_refuses_unknown_ones():
    page = "text\n<!-- results: twin_states -->\nold typed table\n<!-- /results -->\nafter\n"
    rendered = results.render_page(page)
    assert "old typed table" not in rendered and rendered.endswith("<!-- /results -->\nafter\n")
    with pytest.raises(ValueError, match="unknown results block 'nope'"):
        results.render_page("<!-- results: nope -->\n<!-- /results -->\n")


def _fake_units(calls: list[str], fail: set[str]) -> list[campaign.Unit]:
    def make(name: str) -> campaign.Unit:
        def run(work: Path) -> dict:
            calls.append(name)
            if name in fail:
                raise KeyboardInterrupt  # cut off mid-unit
            return {"value": name}

        return campaign.Unit("fake", name, "fake/kind", 60.0, run)

    return [make("a"), make("b"), make("c")]


def test_queue_skips_finished_units_and_keeps_a_cut_off_unit_pending(results_dir, tmp_path,
                                                                     monkeypatch):
    calls: list[str] = []
    monkeypatch.setattr(campaign, "all_units", lambda: _fake_units(calls, {"b"}))
    monkeypatch.setattr(campaign, "pin", lambda cpus: "test")
    results.write_unit("fake", "a", {"value": "a", "unit_seconds": 600.0})
    with pytest.raises(KeyboardInterrupt):
        campaign.main(["--work", str(tmp_path / "work")])
    assert calls == ["b"]  # a was committed already: skipped
    assert [u.name for u in campaign.pending()] == ["b", "c"]
    assert (tmp_path / "work" / "timing" / "fake__b.json").exists()
    # ETA of a pending unit of the same kind: the measured 600 s, not the 60 s estimate.
    eta = campaign.eta_seconds(tmp_path / "work", campaign.pending())
    assert eta[1] == pytest.approx(600.0)
    calls.clear()
    monkeypatch.setattr(campaign, "all_units", lambda: _fake_units(calls, set()))
    campaign.main(["--work", str(tmp_path / "work")])
    assert calls == ["b", "c"] and campaign.pending() == []
    record = json.loads((results_dir / "fake" / "c.json").read_text())
    assert record["value"] == "c" and record["unit_seconds"] >= 0
    # A landed unit's time is in its record: a later run of it (a record that no longer
    # meets its protocol) measures its own time from 0.
    assert not (tmp_path / "work" / "timing" / "fake__b.json").exists()


def test_units_that_join_the_queue_while_it_runs_are_run_by_it(results_dir, tmp_path,
                                                                monkeypatch):
    """The confirmation units are listed only once the screen is complete: a queue read once
    at its start stopped after the screen, leaving them for the next session."""
    calls: list[str] = []
    first, later = _fake_units(calls, set())[:2]
    joins = campaign.Unit("fake", "joins", "fake/kind", 60.0, lambda w: {"value": "joins"})
    monkeypatch.setattr(campaign, "all_units",
                        lambda: [first, later] + ([joins] if first.done else []))
    monkeypatch.setattr(campaign, "pin", lambda cpus: "test")
    campaign.main(["--work", str(tmp_path / "work")])
    assert calls == ["a", "b"] and campaign.pending() == []
    assert json.loads((results_dir / "fake" / "joins.json").read_text())["value"] == "joins"


def test_the_campaign_restarts_with_changed_code_between_units(results_dir, tmp_path,
                                                               monkeypatch, capsys):
    """A fix committed while the queue runs reaches its next unit: without a restart a
    screen unit landed without the loss curves the new code records."""
    import subprocess

    calls: list[str] = []
    monkeypatch.setattr(campaign, "all_units", lambda: _fake_units(calls, set())[:2])
    monkeypatch.setattr(campaign, "pin", lambda cpus: "test")
    prints = iter([(("a.py", 1.0),), (("a.py", 2.0),)])  # changed after the first unit
    monkeypatch.setattr(campaign, "code_fingerprint", lambda: next(prints))

    class Restarted(Exception):
        pass

    def execv(path, argv):
        raise Restarted(argv)

    monkeypatch.setattr(campaign.os, "execv", execv)
    monkeypatch.setattr(subprocess, "run", lambda *a, **k: subprocess.CompletedProcess(
        a, 0, "", ""))  # the new code lists the queue
    with pytest.raises(Restarted):
        campaign.main(["--work", str(tmp_path / "work")])
    assert calls == ["a"]  # restarted before the next unit
    assert "code changed: restarting" in capsys.readouterr().out


def test_a_campaign_whose_new_code_is_broken_goes_on_with_the_old(results_dir, tmp_path,
                                                                   monkeypatch, capsys):
    import subprocess

    calls: list[str] = []
    monkeypatch.setattr(campaign, "all_units", lambda: _fake_units(calls, set())[:2])
    monkeypatch.setattr(campaign, "pin", lambda cpus: "test")
    prints = iter([(("a.py", 1.0),), (("a.py", 2.0),), (("a.py", 2.0),)])
    monkeypatch.setattr(campaign, "code_fingerprint", lambda: next(prints))
    monkeypatch.setattr(subprocess, "run", lambda *a, **k: subprocess.CompletedProcess(
        a, 1, "", "SyntaxError: invalid syntax"))
    monkeypatch.setattr(campaign.os, "execv", lambda *a: pytest.fail("restarted"))
    campaign.main(["--work", str(tmp_path / "work")])
    assert calls == ["a", "b"]
    assert "does not list the queue" in capsys.readouterr().out


def test_between_units_the_log_lists_the_next_few_and_counts_the_rest(results_dir, tmp_path,
                                                                     capsys):
    def unit(name: str, needs: str | None = None) -> campaign.Unit:
        return campaign.Unit("twin_states", name, "twin_states/fb", 60.0, lambda w: {},
                             needs=needs)

    units = [unit(f"fb_s{i}") for i in range(7)] + [unit("bf", "native_bf16")]
    campaign.print_queue(tmp_path, units, brief=True)
    out = capsys.readouterr().out
    assert "fb_s4" in out and "fb_s5" not in out and "twin_states/bf" not in out
    bf16 = campaign.can_run(units[-1]) is None
    assert f"runnable here, by benchmark: twin_states {7 + bf16}" in out
    assert "8 pending, ETA" in out
    campaign.print_queue(tmp_path, units)  # in full: every unit
    assert "fb_s6" in capsys.readouterr().out


def test_a_units_time_leaves_out_a_pause_of_its_process():
    """A screen unit whose process stood still for 52 minutes (its training log shows the
    gap) recorded 64 minutes for about 11 of running, and every later screen's ETA said an
    hour."""
    now = [100.0]
    clock = campaign.RunningClock(seconds=30.0, period=10.0, clock=lambda: now[0])
    for step in (10, 10, 13):  # ticks on time, or a little late under load
        now[0] += step
        clock.tick()
    assert clock.seconds == 30 + 33
    now[0] += 3120  # stopped: no tick for 52 minutes
    assert clock.tick() == 30 + 33 + 20  # at most two periods of a pause count


def test_a_stale_git_lock_is_named_before_the_queue_starts(tmp_path, monkeypatch, capsys):
    """A session's end killed git mid-commit: its index.lock made every later unit's commit
    fail, each with the same message at the end of a long log."""
    import os

    draw_into(tmp_path, monkeypatch)
    (tmp_path / ".git").mkdir()
    assert results.stale_git_lock() is None
    lock = tmp_path / ".git" / "index.lock"
    lock.touch()
    assert results.stale_git_lock() is None  # a git at work holds it for a moment
    os.utime(lock, (0, 0))
    assert results.stale_git_lock() == lock
    monkeypatch.setattr(campaign, "pending", lambda only: [])
    monkeypatch.setattr(campaign, "pin", lambda cpus: "no cores")
    campaign.main(["--commit", "--work", str(tmp_path / "work")])
    assert f"warning: {lock} is left from a git that did not finish" in capsys.readouterr().out


def test_a_failing_unit_stays_pending_and_the_queue_goes_on(results_dir, tmp_path,
                                                            monkeypatch):
    def broken(work):
        raise RuntimeError("a bug in one benchmark")

    units = [campaign.Unit("fake", "bad", "fake/kind", 1.0, broken),
             campaign.Unit("fake", "good", "fake/kind", 1.0, lambda w: {"value": 1})]
    monkeypatch.setattr(campaign, "all_units", lambda: units)
    monkeypatch.setattr(campaign, "pin", lambda cpus: "test")
    with pytest.raises(SystemExit, match="1 unit.*failed: fake/bad"):
        campaign.main(["--work", str(tmp_path / "work")])
    assert [u.name for u in campaign.pending()] == ["bad"]


def test_before_a_deadline_only_units_that_can_finish_start(results_dir, tmp_path, monkeypatch,
                                                            capsys):
    """A unit whose ETA runs past --deadline is not started (its work would be lost with the
    machine); a later, shorter one runs instead, and both are in the log."""
    ran = []
    units = [campaign.Unit("fake", "long", "fake/long", 7200.0, lambda w: ran.append("long")),
             campaign.Unit("fake", "short", "fake/short", 60.0,
                           lambda w: ran.append("short") or {"value": 1})]
    monkeypatch.setattr(campaign, "all_units", lambda: units)
    monkeypatch.setattr(campaign, "pin", lambda cpus: "test")
    in_30_min = time.strftime("%H:%M", time.localtime(time.time() + 1800))
    campaign.main(["--work", str(tmp_path / "work"), "--deadline", in_30_min])
    assert ran == ["short"] and [u.name for u in campaign.pending()] == ["long"]
    assert f"skip: fake/long: ~120 min would run past --deadline {in_30_min}" in \
        capsys.readouterr().out
    now = time.mktime((2026, 12, 21, 20, 0, 0, 0, 0, -1))
    assert campaign.parse_deadline("20:50", now) - now == 3000  # later today
    assert campaign.parse_deadline("19:00", now) - now == 23 * 3600  # tomorrow
    with pytest.raises(SystemExit, match="give HH:MM"):
        campaign.parse_deadline("soon")


def test_units_that_need_native_bf16_are_skipped_where_it_is_missing(monkeypatch):
    import srcp_sb3.common.hardware as hardware

    unit = campaign.Unit("x", "y", "x/y", 1.0, lambda w: {}, needs="native_bf16")
    monkeypatch.setattr(hardware, "machine", lambda: {"native_bf16_cpu": False})
    assert "native bf16" in campaign.can_run(unit)
    monkeypatch.setattr(hardware, "machine", lambda: {"native_bf16_cpu": True})
    assert campaign.can_run(unit) is None


def test_a_unit_that_reads_other_units_waits_until_they_land(results_dir):
    unit = next(u for u in campaign.all_units() if u.key == "twin_weights/fb_s0")
    assert campaign.can_run(unit) == "waits for twin_states/fb_s0, twin_control/fb_s0"
    results.write_unit("twin_states", "fb_s0", _twin_unit("fb", 0, 90.0, 95.0))
    results.write_unit("twin_control", "fb_s0", {"method": "fb", "seed": 0})
    assert campaign.can_run(unit) is None


def test_the_default_timing_is_compared_with_the_authors_at_every_twin_seed(results_dir):
    """The authors' target timing is the library's default: HILP and SRCP have its cell at
    every twin seed, extra ones included, and a cell's weight distances wait for it."""
    keys = {u.key for u in campaign.all_units()}
    for method in campaign.TIMED_METHODS:
        for seed in (*campaign.TWIN_SEEDS, *campaign.EXTRA_SEEDS[method]):
            assert f"twin_timing/{method}_s{seed}" in keys
    assert not any(k.startswith("twin_timing/fb_") for k in keys)  # FB has no such targets
    unit = next(u for u in campaign.all_units() if u.key == "twin_weights/srcp_s5")
    assert campaign.can_run(unit) == ("waits for twin_states/srcp_s5, twin_control/srcp_s5, "
                                      "twin_timing/srcp_s5")


def test_every_renderer_renders_units_of_its_benchmark(results_dir, tmp_path, monkeypatch):
    # What each benchmark's units will hold when they land: each page's renderer must take
    # them (a renderer that fails would only be found when the campaign commits a unit).
    draw_into(tmp_path, monkeypatch)
    (tmp_path / "docs" / "benchmarks").mkdir(parents=True)
    tasks = ("flip", "run", "stand", "walk")
    ret = {t: 10.0 + i for i, t in enumerate(tasks)}
    losses = {"phi_loss": 1.0, "sf_loss": 2.0}
    for seed in (0, 1, 2):
        results.write_unit("twin_pixels", f"srcp_s{seed}", {
            "seed": seed, "steps": 1000, "batch_size": 64, "width": 256, "transitions": 30000,
            "eval_episodes": 5, "precision": "fp32", "ours": ret, "theirs": ret,
            "losses_at": {"ours": {"1000": losses}, "theirs": {"1000": losses}}})
    episodes = {t: [v - 1.0, v + 1.0] for t, v in ret.items()}
    results.write_unit("pixel_curves", "random", {"returns": ret, "episodes": episodes,
                                                  "eval_episodes": 10})
    results.write_unit("pixel_curves", "step_time", {
        "threads": 1, "precision": "fp32", "ms_per_step": {"srcp": 500.0},
        "hours_for_10k": {"srcp": 1.4}})
    for budget in (2000, 4000):
        results.write_unit("pixel_curves", f"srcp_s0_{budget}", {
            "method": "srcp", "seed": 0, "steps": budget, "returns": ret, "episodes": episodes,
            "eval_episodes": campaign.CURVE_EPISODES})
    steps = list(range(0, 301, 10))
    diag = [{"step": s, **{k: 1.0 + (s > 150) * s for k in ("h_drift", "phi_norm")}}
            for s in steps]
    for method in ("srcp", "srcp_no_se"):
        results.write_unit("stability", f"diagnose_states_{method}_s0", {
            "obs_type": "states", "method": method, "seed": 0, "steps": 300,
            "batch_size": 8, "losses": {"columns": ["step", "phi_loss", "sf_loss"],
                                        "rows": [[s, 0.1 * (1 + s), 0.2] for s in steps]},
            "diagnostics": diag})
        results.write_unit("stability", f"screen_{method}_s0", {
            "variant": method, "settings": {}, "seed": 0, "steps": 300, "returns": ret,
            "final_losses": losses})
    assert "paired difference 0.0 [0.0, 0.0]" in results.render_twin_pixels()
    assert "authors' target timing on the same batches: not run yet" in \
        results.render_twin_pixels()
    results.write_unit("twin_pixels", "srcp_timing_s1", {
        "seed": 1, "steps": 1000, "precision": "fp32", "authors_timing": True,
        "ours": {t: v - 2.0 for t, v in ret.items()},
        "losses_at": {"ours_fp32-timing": {"1000": losses}}})
    # With the bf16 units too (the two controls' sentences once shared a variable).
    results.write_unit("twin_pixels", "srcp_bf16_s0", {
        "seed": 0, "steps": 1000, "precision": "bf16", "ours": {t: v + 1.0 for t, v in
                                                                 ret.items()},
        "losses_at": {"ours_bf16": {"1000": losses}}})
    pixels = results.render_twin_pixels()
    assert "| 1 | 11.5 | 11.5 | +0.0 | 9.5 |" in pixels and "| 3 |" not in pixels  # not a seed
    assert "| 0 | 11.5 | 11.5 | +0.0 | — |" in pixels  # no timing control for seed 0
    assert ("target timing (`phi_targets_in_loss=True`) on the same batches and draws "
            "(1 seed(s)): 9.5; − ours -2.0, − authors' -2.0.") in pixels
    assert ("Ours in bf16 on the same batches (1 seed(s)): 12.5; bf16 − fp32 1.0; φ / ψ loss "
            "at step 1000, mean over those seeds: bf16 1 / 2, fp32 1 / 2. **bf16 on pixels, "
            "by the rule above: not decided yet (1 of 3 seeds paired).**") in pixels
    # A bf16 run whose first update shows other batches (data collected on another machine)
    # is listed, not paired with the fp32 twin.
    results.write_unit("twin_pixels", "srcp_bf16_s2", {
        "seed": 2, "steps": 1000, "precision": "bf16", "ours": ret,
        "same_batches": {"holds": False, "max_rel": 0.03, "tolerance": 1e-4},
        "losses_at": {"ours_bf16": {"1000": losses}}})
    pixels = results.render_twin_pixels()
    assert "Ours in bf16 on the same batches (1 seed(s))" in pixels
    assert "bf16 seed(s) 2 (3.0e-02 > 0.0001)" in pixels
    curves = results.render_pixel_curves()
    assert "| SRCP | 11.5 | 11.5 |" in curves and "500 ms per step" in curves
    assert (tmp_path / "docs" / "benchmarks" / "pixel_curves.png").stat().st_size > 0
    diagnosis = results.render_stability_diagnosis()
    # h_drift doubles from its step-100 level at step 160 and stays there.
    assert "| `h_drift` | ↑ 160 |" in diagnosis
    assert (tmp_path / "docs" / "benchmarks" / "stability_states.png").exists()
    assert "| srcp_no_se | the default | 1 |" in results.render_stability_screen()


def test_onset_says_which_way_and_when_a_quantity_leaves_its_level_for_good():
    import stability

    x = np.arange(0, 1001, 10.0)
    falling = np.where(x < 400, 1.0, 0.3)
    rising = np.where(x < 700, 1.0, 5.0)
    bouncing = np.where((x > 300) & (x < 500), 5.0, 1.0)  # back to its level: never
    assert stability.onset(x, falling) == "↓ 400"
    assert stability.onset(x, rising) == "↑ 700"
    assert stability.onset(x, bouncing) == "–"


def test_twin_why_separates_evaluation_code_from_training(results_dir, tmp_path, monkeypatch):
    # The same networks score the same under both codes (code effect 0, skills equal); the
    # gap is in the weights; another random stream moves ours by +2 on every seed.
    draw_into(tmp_path, monkeypatch)  # the figure goes beside the twin page
    (tmp_path / "benchmarks" / "twin").mkdir(parents=True)
    tasks = ("flip", "run", "stand", "walk")
    z = [[1.0, 0.0], [0.6, 0.8]]
    for seed, base in enumerate([50.0, 80.0, 20.0]):
        results.write_unit("twin_states", f"fb_s{seed}", _twin_unit("fb", seed, base - 5, base))
        cells = {f"{code}_code_{w}_weights": {
            "returns": {t: (base - 5 if w == "ours" else base) + i for i, t in enumerate(tasks)},
            "skills": {t: z for t in tasks}} for code in ("ours", "theirs")
            for w in ("ours", "theirs")}
        results.write_unit("twin_cross", f"fb_s{seed}", {"method": "fb", "seed": seed,
                                                         "cells": cells})
        results.write_unit("twin_control", f"fb_s{seed}", {
            "method": "fb", "seed": seed, "stream_seed": seed + 100,
            "ours": {t: base - 3 + i for i, t in enumerate(tasks)}})
        if seed < 2:  # the deviation's share: moving the targets as theirs closes the gap
            results.write_unit("twin_timing", f"fb_s{seed}", {
                "method": "fb", "seed": seed, "ours": {t: base + i for i, t in enumerate(tasks)}})
        results.write_unit("twin_weights", f"fb_s{seed}", {"method": "fb", "seed": seed,
                                                           "relative_distance": {
            "authors": {"actor.policy": 0.1, "representation.features": 0.2},
            "stream": {"actor.policy": 0.1, "representation.features": 0.0}}})
    row = next(line for line in results.render_twin_why().splitlines()
               if line.startswith("| FB |"))
    gap, code, cosine, weights, stream, timing, noise, distance = (
        c.strip() for c in row.strip("|").split("|")[1:])
    assert distance == "0.150 / 0.050 / — (φ alone: 0.200 / 0.000) (n = 3)"
    assert gap == "-5.0 [-5.0, -5.0] (n = 3)" and weights == gap
    assert code.startswith("+0.00 (max abs 0.00, n = 6)")
    assert cosine == "1.0000"
    assert stream == "+2.0 [+2.0, +2.0] (n = 3)"
    assert timing == "+5.0 (n = 2) / +0.0 (n = 2)"
    # Controls: +2, +2, +2 (stream) and +5, +5 (timing): RMS √((3·4 + 2·25) / 5) = 3.5;
    # the gap −5 over 3 seeds is −5 / (3.5 / √3) SEs; the gaps' own RMS is 5.
    assert noise == f"5.0 / 3.5 (n = 3 / 5); {-5 / (np.sqrt(62 / 5) / np.sqrt(3)):+.1f} SE"
    assert (tmp_path / "benchmarks" / "twin" / "twin_why.png").stat().st_size > 0


def test_the_screen_shows_each_variants_losses_beside_its_returns(results_dir, tmp_path,
                                                                   monkeypatch):
    """Whether a variant keeps φ and ψ bounded is read off their curves, not one number."""
    import stability

    draw_into(tmp_path, monkeypatch)  # the figure goes beside the page
    progress = tmp_path / "progress.csv"
    progress.write_text("train/phi_loss,train/n_updates,train/sf_loss\n0.5,60,1.0\n"
                        "0.25,120,\n")
    curve = stability.loss_curve(progress)
    assert curve["step"] == [60.0, 120.0] and curve["phi_loss"] == [0.5, 0.25]
    assert curve["sf_loss"][0] == 1.0 and np.isnan(curve["sf_loss"][1])
    for variant, seed in (("srcp", 0), ("std_floor", 0), ("std_floor", 1)):
        results.write_unit("stability", f"screen_{variant}_s{seed}", {
            "variant": variant, "settings": stability.VARIANTS[variant], "seed": seed,
            "steps": 3000, "returns": {"walk": 50.0 + seed},
            "final_losses": {"phi_loss": 0.25, "sf_loss": 1.0}, "loss_curve": curve})
    page = results.render_stability_screen()
    assert "| std_floor | `encoder_std_floor=0.5` | 2 |" in page
    assert "![the variants' φ and ψ losses](stability_screen.png)" in page
    assert (tmp_path / "docs" / "benchmarks" / "stability_screen.png").stat().st_size > 0


def test_the_screen_pairs_each_variant_with_srcp_on_the_same_seed(results_dir):
    """Seeds share data and start, so a variant is read against SRCP seed by seed; the page
    says in words which variants' paired CIs leave 0."""
    import stability

    returns = {"srcp": (50.0, 60.0, 70.0), "std_floor": (45.0, 56.0, 64.0),
               "phi_tau": (55.0, 55.0, 75.0)}
    for variant, by_seed in returns.items():
        for seed, value in enumerate(by_seed):
            results.write_unit("stability", f"screen_{variant}_s{seed}", {
                "variant": variant, "settings": stability.VARIANTS[variant], "seed": seed,
                "steps": 3000, "returns": {"walk": value, "run": value},
                "final_losses": {"phi_loss": 1.0, "sf_loss": 2.0}})
    page = results.render_stability_screen()
    assert "| std_floor | `encoder_std_floor=0.5` | 3 | 55.0 [" in page
    assert "| -5.0 [-6.0, -4.0] |" in page  # −5, −4, −6: not the unpaired 55 − 60
    assert "| srcp | the default | 3 | 60.0 [50.0, 70.0] | – |" in page
    assert ("the paired difference's 95% CI below 0 for `std_floor`; includes 0 for "
            "`phi_tau`.") in page


def test_the_screen_reads_each_loss_against_the_scale_it_fits(results_dir, tmp_path):
    """A TD loss grows with the square of its targets: √(φ loss)/|V| and √(ψ loss)/|Q| say
    whether a loss rises because the fit worsens or because the values grow. Units recorded
    before the scales were kept get them from their run folders' logs, nothing else
    changed."""
    import stability

    progress = stability.screen_run(tmp_path, "phi_lr", 0) / "progress.csv"
    progress.parent.mkdir(parents=True)
    progress.write_text("train/n_updates,train/phi_loss,train/sf_loss,train/phi_value,train/q\n"
                        "100,0.25,1.0,-2.0,4.0\n200,4.0,9.0,-10.0,30.0\n")
    old = {"variant": "phi_lr", "settings": {"phi_lr_scale": 1.0}, "seed": 0, "steps": 200,
           "returns": {"walk": 40.0}, "final_losses": {"phi_loss": 4.0, "sf_loss": 9.0},
           "git": {"commit": "a" * 40, "dirty": False}}
    results.write_unit("stability", "screen_phi_lr_s0", old)
    results.write_unit("stability", "screen_srcp_s0", {  # has its scales: left as it is
        "variant": "srcp", "settings": {}, "seed": 0, "steps": 200, "returns": {"walk": 50.0},
        "final_losses": {"phi_loss": 1.0, "sf_loss": 4.0},
        "final_scales": {"phi_value": -4.0, "q": -8.0}})
    before = results.unit_path("stability", "screen_srcp_s0").read_text()
    assert stability.refresh_curves(tmp_path) == ["screen_phi_lr_s0"]
    unit = results.load_units("stability")["screen_phi_lr_s0"]
    assert unit["final_scales"] == {"phi_value": -6.0, "q": 17.0}  # the last rows' mean
    assert unit["loss_curve"]["phi_value"] == [-2.0, -10.0]
    assert unit["returns"] == old["returns"] and unit["git"] == old["git"]
    assert "curves_reread" in unit
    assert results.unit_path("stability", "screen_srcp_s0").read_text() == before
    assert stability.refresh_curves(tmp_path) == []  # once only
    ratio = stability._curve(unit["loss_curve"], "phi_relative")
    assert ratio == pytest.approx([0.25, 0.2])  # √0.25/2, √4/10
    page = results.render_stability_screen()
    # srcp: √1/4 = 0.25 and √4/8; phi_lr: its final rows' means 2.12, 6, √2.125/6 ≈ 0.243
    assert "| srcp | 1 | 4 | 0.25 | 4 | 8 | 0.25 |" in page
    assert "| phi_lr | 2.12 | 6 | 0.243 | 5 | 17 | 0.132 |" in page


def test_a_confirmation_run_starts_from_the_screens_run_of_its_variant_and_seed(tmp_path):
    """The confirmation's 3000-step runs of SRCP and its variants on seeds 0-2 are the
    screen's runs (same protocol, data and seed): copied, not trained again (~90 min)."""
    import stability

    source = stability.screen_run(tmp_path, "std_floor", 1)
    source.mkdir(parents=True)
    (source / "model.zip").write_text("trained")
    folder = tmp_path / "confirm" / "std_floor_s1"
    folder.parent.mkdir()
    (folder.parent / "std_floor_s1.copying").mkdir()  # a copy cut off earlier
    assert stability.start_from_screen(tmp_path, "std_floor", 1, folder)
    assert (folder / "model.zip").read_text() == "trained"
    assert not (folder.parent / "std_floor_s1.copying").exists()
    assert not stability.start_from_screen(tmp_path, "std_floor", 1, folder)  # it has a run
    for arm, seed in (("hilp", 1), ("std_floor", 3)):  # no screen run of that arm or seed
        assert not stability.start_from_screen(tmp_path, arm, seed, tmp_path / f"{arm}{seed}")


def _write_screen(returns: dict[str, float],
                  final: dict[str, tuple[float, float]] | None = None) -> None:
    """Every variant's screen units, each seed with ``returns`` on every task (and the final
    φ and ψ losses ``final``)."""
    import stability

    for variant in stability.VARIANTS:
        for seed in stability.SCREEN_SEEDS:
            record = {"variant": variant, "settings": {}, "seed": seed, "steps": 3000,
                      "returns": {t: returns[variant] for t in ("flip", "run", "stand",
                                                                 "walk")}}
            if final:
                record["final_losses"] = {"phi_loss": final[variant][0],
                                          "sf_loss": final[variant][1]}
            results.write_unit("stability", f"screen_{variant}_s{seed}", record)


def test_confirmation_takes_the_variants_that_beat_srcp_or_hold_its_losses_down(results_dir):
    import stability

    tasks = ("flip", "run", "stand", "walk")
    means = {"srcp": 50.0, "std_floor": 60.0, "phi_tau": 40.0, "phi_lr": 55.0,
             "phi_input_norm": 52.0}  # beats srcp, but only the best two are confirmed
    assert set(means) == set(stability.VARIANTS)
    for variant, m in means.items():
        for seed in stability.SCREEN_SEEDS:
            if variant == "phi_lr" and seed == 2:
                continue  # the screen is incomplete: nothing is confirmed yet
            results.write_unit("stability", f"screen_{variant}_s{seed}", {
                "variant": variant, "settings": stability.VARIANTS[variant], "seed": seed,
                "steps": 3000, "returns": {t: m for t in tasks}})
    assert stability.confirm_arms() is None
    results.write_unit("stability", "confirm_srcp_s0_3000", {
        "arm": "srcp", "seed": 0, "steps": 3000, "returns": {t: 50.0 for t in tasks}})
    assert "1 confirmation runs (their number waits for the screen)" in \
        results.render_readme_summary()  # a screen unit re-queued after confirmations ran
    results.unit_path("stability", "confirm_srcp_s0_3000").unlink()
    results.write_unit("stability", "screen_phi_lr_s2", {
        "variant": "phi_lr", "settings": {}, "seed": 2, "steps": 3000,
        "returns": {t: 55.0 for t in tasks}})
    assert stability.confirm_arms() == ["std_floor", "phi_lr", "srcp", "hilp", "fb"]
    assert ("`std_floor`, `phi_lr`, `phi_input_norm` beat SRCP's mean; the confirmation "
            "takes `std_floor`, `phi_lr` (below).") in results.render_stability_screen()
    assert ("0 of 50 confirmation runs; screen (walker states, 3000 steps, n = 3 seeds): "
            "SRCP 50.0, best variant `std_floor` 60.0 |") in results.render_readme_summary()
    # SRCP best on returns: the best-returning variant that ends with lower φ and ψ losses
    # is confirmed (does holding them down pay off at 8000 steps?); phi_tau returns more but
    # its ψ ends higher
    final = {"srcp": (3.5, 12.0), "std_floor": (1.4, 7.7), "phi_tau": (10.0, 160.0),
             "phi_lr": (1.4, 11.0), "phi_input_norm": (1.1, 6.8)}
    returns = {"srcp": 90.0, "std_floor": 20.0, "phi_tau": 60.0, "phi_lr": 30.0,
               "phi_input_norm": 10.0}
    _write_screen(returns, final)
    assert stability.confirm_arms() == ["phi_lr", "srcp", "hilp", "fb"]
    assert ("No variant's mean beats SRCP's; the confirmation takes `phi_lr`, the "
            "best-returning of those") in results.render_stability_screen()
    final = {v: (9.0, 99.0) if v != "srcp" else f for v, f in final.items()}
    _write_screen(returns, final)  # none beats SRCP or holds its losses down: none confirmed
    assert stability.confirm_arms() == []
    assert "nothing is confirmed, and this table is the finding" in \
        results.render_stability_screen()
    _write_screen(means)
    names = [u.name for u in stability.units(campaign.Unit) if u.name.startswith("confirm_")]
    assert names[:5] == [f"confirm_{a}_s0_3000" for a in stability.confirm_arms()]
    assert names[-1] == "confirm_fb_s4_8000" and len(names) == 5 * 5 * 2
    for arm, value in (("std_floor", 70.0), ("srcp", 50.0)):
        for seed in (0, 1, 2):
            results.write_unit("stability", f"confirm_{arm}_s{seed}_3000", {
                "arm": arm, "method": "srcp", "seed": seed, "steps": 3000,
                "returns": {t: value + seed for t in tasks},
                "final_losses": {"phi_loss": 1.0, "sf_loss": 2.0}})
    text = results.render_stability_confirm()
    assert "**3000 steps**" in text and "P(std_floor > method)" in text
    assert "| srcp | 51.0 (50.0–52.0) | 3 | 1.00 (1.00–1.00) |" in text


def test_zero_shot_page_is_the_confirmations_baselines_beside_random_actions(results_dir,
                                                                            monkeypatch):
    """The zero-shot page's table is rendered from the confirmation's SRCP, HILP and FB
    units and the random-action units: tasks in the domain's order, a column per method and
    budget, training seconds summed over the runs each one continued."""
    import stability

    tasks = ("flip", "run", "stand", "walk")
    results.write_unit("stability", "screen_srcp_s0", {
        "variant": "srcp", "seed": 0, "steps": 3000, "returns": {t: 1.0 for t in tasks},
        "train_seconds": 100.0})
    for seed in (0, 1, 2):
        for arm, value in (("srcp", 50.0), ("hilp", 40.0), ("phi_lr", 45.0)):
            results.write_unit("stability", f"confirm_{arm}_s{seed}_3000", {
                "arm": arm, "seed": seed, "steps": 3000,
                "returns": {t: value + seed for t in tasks},
                "train_seconds_this_unit": 5.0 if arm == "srcp" and seed == 0 else 200.0,
                "started_from_screen_run": arm == "srcp" and seed == 0})
        results.write_unit("stability", f"random_s{seed}", {
            "arm": "random", "seed": seed, "returns": {t: 10.0 for t in tasks}})
    results.write_unit("stability", "confirm_srcp_s0_8000", {
        "arm": "srcp", "seed": 0, "steps": 8000, "returns": {t: 70.0 for t in tasks},
        "train_seconds_this_unit": 300.0, "started_from_screen_run": False})
    units = results.load_units("stability")
    assert results._train_seconds(units["confirm_srcp_s0_8000"], units) == 405.0
    draw_into(results_dir.parent, monkeypatch)
    text = results.render_zero_shot_small()
    assert (results_dir.parent / "docs/benchmarks/zero_shot_small_campaign.png").stat().st_size
    assert "(zero_shot_small_campaign.png)" in text
    header = "| task | SRCP 3k | HILP 3k | SRCP 8k | random actions |"
    assert header in text and "PHI_LR" not in text  # the variants are the stability page's
    rows = text.split(header)[1].splitlines()[2:]
    assert [r.split(" | ")[0] for r in rows[:4]] == [f"| {t}" for t in stability_tasks()]
    assert "| seeds | 3 | 3 | 1 | 3 |" in text
    assert "| training s/run | 168 | 200 | 405 | – |" in text  # (105 + 200 + 200) / 3
    assert "| random actions | 10.0 (10.0–10.0) | 3 | 1.00 (1.00–1.00) |" in text
    summary = results.render_readme_summary()
    assert ("| SRCP, HILP and FB zero-shot (walker states, 8000 steps, zero_shot_small.py's "
            "protocol) | SRCP 70.0 (n = 1); random actions 10.0 [10.0, 10.0] (n = 3) |") \
        in summary
    assert "P(phi_lr > method)" in results.render_stability_confirm()
    assert "| random actions | 10.0 (10.0–10.0) | 3 | 1.00" in results.render_stability_confirm()
    names = [u.name for u in stability.units(campaign.Unit)]
    assert [n for n in names if n.startswith("random_")] == [
        f"random_s{s}" for s in stability.CONFIRM_SEEDS]


def stability_tasks() -> tuple[str, ...]:
    import srcp_gym

    return srcp_gym.DOMAINS["walker"].tasks


def test_pixel_curves_stop_where_about_two_hours_of_one_core_end(results_dir):
    assert campaign.planned_budgets(None) == campaign.CURVE_BUDGETS  # not measured yet
    assert campaign.planned_budgets(2500.0) == (2000,)  # 2.5 s/step: 2000 steps ≈ 1.4 h
    assert campaign.planned_budgets(1000.0) == (2000, 4000, 6000, 8000)
    assert campaign.planned_budgets(30_000.0) == (2000,)  # the first budget always runs
    results.write_unit("pixel_curves", "step_time", {
        "threads": 1, "precision": "fp32", "ms_per_step": {"srcp": 2500.0, "hilp": 700.0,
                                                            "fb": 500.0},
        "hours_for_10k": {"srcp": 6.9, "hilp": 1.9, "fb": 1.4}})
    queued = [u.name for u in campaign.all_units() if u.benchmark == "pixel_curves"]
    assert "srcp_s0_2000" in queued and "srcp_s0_4000" not in queued
    assert "hilp_s0_10000" in queued and "fb_s0_10000" in queued
    assert ("SRCP stops at 2000 steps: one core cannot reach 10000 steps"
            in results.render_pixel_curves())


def test_curves_planned_in_bf16_wait_for_native_bf16(results_dir, monkeypatch):
    """A curve continues one run folder: every budget trains in the precision the step time
    was measured in, never a bf16 run resumed on a CPU where bf16 is ~13× slower."""
    from srcp_sb3.common import hardware

    def curve_units():
        return [u for u in campaign.all_units() if u.benchmark == "pixel_curves"
                and u.name not in ("step_time", "random")]

    step = {"threads": 1, "ms_per_step": {"srcp": 500.0, "hilp": 480.0, "fb": 290.0},
            "hours_for_10k": {"srcp": 1.4, "hilp": 1.3, "fb": 0.8}}
    results.write_unit("pixel_curves", "step_time", {**step, "precision": "fp32"})
    assert all(u.needs is None for u in curve_units())
    results.write_unit("pixel_curves", "step_time", {**step, "precision": "bf16"})
    units = curve_units()
    assert units and all(u.needs == "native_bf16" for u in units)
    monkeypatch.setattr(hardware, "machine", lambda: {"native_bf16_cpu": False})
    assert "needs a CPU with native bf16" in campaign.can_run(units[0])
    monkeypatch.setattr(hardware, "machine", lambda: {"native_bf16_cpu": True})
    assert campaign.can_run(units[0]) is None


def test_the_long_equivalence_sets_the_sides_drift_beside_ours_from_itself(results_dir,
                                                                           tmp_path,
                                                                           monkeypatch):
    """SRCP's sides part beyond the bound after ~800 float64 updates: whether that is the
    authors' code computing something else or SRCP's training amplifying rounding is read
    off the control, ours from the same weights nudged by 1e-15."""
    draw_into(tmp_path, monkeypatch)  # the figure goes beside the twin page
    (tmp_path / "benchmarks" / "twin").mkdir(parents=True)
    grows = {"50": 1e-13, "250": 1e-11, "500": 1e-9, "750": 1e-6 * 3, "1000": 1e-2}
    flat = {m: 1e-14 for m in grows}
    half = {m: v / 2 for m, v in grows.items()}
    cases = [{"agent": a, "obs_type": "states", "loss_max": 1e-12, "param_max": max(by.values()),
              "loss_worst": "", "param_worst": "", "passed": max(by.values()) <= 1e-6,
              "param_max_by_update": by, "control_max_by_update": control}
             for a, by, control in (("srcp", grows, half), ("hilp", flat, flat),
                                    ("fb", grows, flat))]
    unit = {"capability": "AVX2", "dtype": "float64", "updates": 1000, "record_every": 50,
            "sizes": {"hidden_dim": 256, "z_dim": 50, "batch_size": 256}, "loss_tol": 1e-6,
            "param_tol": 1e-6, "nudge": 1e-15, "init_seed": 0, "cases": cases}
    results.write_unit("equivalence_long", "float64_AVX2", unit)
    page = results.render_equivalence_long()
    assert "from the authors' initial weights, seed 0) / ours − ours from those weights " \
           "nudged by 1e-15 (the control)" in page
    assert "| after 50 | after 250 | after 500 | after 750 | after 1000 | verdict |" in page
    assert "| AVX2 | SRCP | 1.0e-12 | 1.0e-13 / 5.0e-14 |" in page
    assert "beyond the bound, as ours parts from itself |" in page
    assert "| AVX2 | FB |" in page and "**parts faster than ours from itself**" in page
    assert "| AVX2 | HILP |" in page and "within the bound |" in page
    assert (tmp_path / "benchmarks" / "twin" / "equivalence_long.png").stat().st_size > 0
    summary = results.render_readme_summary()
    assert "| AVX2: SRCP: beyond the bound, as ours parts from itself; HILP: within the " \
           "bound; FB: **parts faster than ours from itself** (n = 1 CPU family) |" in summary
    # With a second family, each family's verdicts are named for it.
    results.write_unit("equivalence_long", "float64_AVX512", {
        **unit, "capability": "AVX512",
        "cases": [{**c, "passed": True, "param_max_by_update": flat} for c in cases]})
    assert "| AVX2: SRCP: beyond the bound, as ours parts from itself; HILP: within the bound; " \
           "FB: **parts faster than ours from itself** — AVX512: SRCP, HILP, FB: within the " \
           "bound (n = 2 CPU families) |" in results.render_readme_summary()


def test_above_random_is_a_stratified_interval_over_episodes():
    rng = np.random.default_rng(0)
    tasks = ("flip", "run", "stand", "walk")
    random = {t: list(rng.normal(30.0, 5.0, 10)) for t in tasks}
    same = {t: list(rng.normal(30.0, 5.0, 5)) for t in tasks}
    better = {t: list(rng.normal(60.0, 5.0, 5)) for t in tasks}
    d, lo, hi = campaign.above_random(better, random)
    assert 25 < d < 35 and lo > 0 and lo < d < hi
    d, lo, hi = campaign.above_random(same, random)
    assert lo < 0 < hi
    assert campaign.above_random(better, random) == campaign.above_random(better, random)
    assert campaign.clearly_above(better, random) and not campaign.clearly_above(same, random)
    nudged = {t: [x + 2.0 for x in v] for t, v in random.items()}  # +2: a sure, small gain
    assert campaign.above_random(nudged, random)[1] > 0
    assert not campaign.clearly_above(nudged, random)  # under 10% of the random level


def _curve_units(levels: dict[tuple[str, int], float], random: float = 30.0) -> None:
    """The (c) units: the step time (planning budgets 2000 and 4000 for every method), the
    random level and one unit per (method, budget) at ``levels``, the protocol's episodes."""
    tasks = ("flip", "run", "stand", "walk")
    results.write_unit("pixel_curves", "step_time", {
        "threads": 1, "precision": "fp32", "ms_per_step": dict.fromkeys(campaign.CURVE_METHODS,
                                                                         2000.0),
        "hours_for_10k": dict.fromkeys(campaign.CURVE_METHODS, 5.6)})
    spread = (-2.0, -1.0, 0.0, 1.0, 2.0)
    results.write_unit("pixel_curves", "random", {
        "method": "random", "eval_episodes": 10, "returns": dict.fromkeys(tasks, random),
        "episodes": {t: [random + x for x in (*spread, *spread)] for t in tasks}})
    for (method, budget), level in levels.items():
        results.write_unit("pixel_curves", f"{method}_s0_{budget}", {
            "method": method, "seed": 0, "steps": budget,
            "eval_episodes": campaign.CURVE_EPISODES, "returns": dict.fromkeys(tasks, level),
            "episodes": {t: [level + spread[i % 5] for i in range(campaign.CURVE_EPISODES)]
                         for t in tasks}})


def test_the_pixel_table_waits_for_the_curves_and_takes_the_first_budget_clear_of_random(
        results_dir, tmp_path, monkeypatch):
    """(d) runs at the first budget where some method is clearly above random, once every
    planned budget of (c) has its unit; seed 0 is the curve's own run."""
    assert campaign.planned_budgets(2000.0) == (2000, 4000)
    levels = {("srcp", 2000): 31.0, ("hilp", 2000): 30.0, ("fb", 2000): 20.0,
              ("srcp", 4000): 31.0, ("hilp", 4000): 45.0}
    _curve_units(levels)
    assert not campaign.curves_complete() and campaign.table_budget() is None
    page = results.render_pixel_table()
    assert "| HILP | +0.0 [" in page and "**+15.0 [" in page  # HILP at 4000: bold
    assert "| FB | _-10.0 [" in page  # clearly below random: italic
    assert "(d) waits for its budget" in page
    assert not [u for u in campaign.all_units() if u.benchmark == "pixel_table"]
    _curve_units({**levels, ("fb", 4000): 30.0})
    assert campaign.curves_complete() and campaign.table_budget() == 4000
    queued = [u.name for u in campaign.all_units() if u.benchmark == "pixel_table"]
    assert queued == [f"{m}_s{s}_4000" for s in campaign.TABLE_SEEDS
                      for m in campaign.CURVE_METHODS]
    assert "clearly above random: **4000 steps**" in results.render_pixel_table()
    tasks = ("flip", "run", "stand", "walk")
    for m, level in (("srcp", 500.0), ("hilp", 300.0), ("fb", 100.0)):
        for seed in campaign.TABLE_SEEDS:
            results.write_unit("pixel_table", f"{m}_s{seed}_4000", {
                "method": m, "seed": seed, "steps": 4000,
                "from_curve_run": seed == 0 and m != "fb",  # FB's curve ran elsewhere
                "returns": {e: dict.fromkeys(tasks, level + 10 * seed)
                            for e in campaign.TABLE_EVALUATIONS}})
    draw_into(tmp_path, monkeypatch)
    page = results.render_pixel_table()
    assert (tmp_path / "docs" / "benchmarks" / "pixel_table.png").stat().st_size > 0
    assert "Seed 0 of FB: its own run with the curve's seed and settings" in page
    assert "**clean** (SRCP 3 seeds, HILP 3 seeds, FB 3 seeds; return ÷ 1000" in page
    assert "**color_hard**" in page and "P(srcp > method)" in page
    assert "| hilp | 3 × 4 | 0.310 (" in page  # IQM of 0.30, 0.31, 0.32
    assert "![(d): the aggregates with their intervals](pixel_table.png)" in page


def test_the_tables_budget_is_decided_before_later_budgets_and_its_seed_0_goes_first(
        results_dir):
    """Later budgets cannot change the first clear one: (d) is queued once every method's
    units up to it have landed, seed 0 (the curves' kept models, on this machine only) ahead
    of the curves' later budgets, the other seeds after them."""
    levels = {("srcp", 2000): 31.0, ("hilp", 2000): 45.0, ("fb", 2000): 30.0}
    _curve_units({k: v for k, v in levels.items() if k[0] != "fb"})
    assert campaign.table_budget() is None  # FB's 2000 has not landed
    _curve_units(levels)
    assert not campaign.curves_complete() and campaign.table_budget() == 2000
    seeds_after = [f"pixel_table/{m}_s{s}_2000" for s in campaign.TABLE_SEEDS[1:]
                   for m in campaign.CURVE_METHODS]
    assert [u.key for u in campaign.pending(["pixel_*"])] == [
        *(f"pixel_table/{m}_s0_2000" for m in campaign.CURVE_METHODS),
        *(f"pixel_curves/{m}_s0_4000" for m in campaign.CURVE_METHODS), *seeds_after]
    assert "clearly above random: **2000 steps**" in results.render_pixel_table()


def test_without_a_budget_clear_of_random_the_pixel_table_is_skipped_and_says_so(
        results_dir):
    _curve_units({(m, b): 30.5 for m in campaign.CURVE_METHODS for b in (2000, 4000)})
    assert campaign.curves_complete() and campaign.table_budget() is None
    assert not [u for u in campaign.all_units() if u.benchmark == "pixel_table"]
    page = results.render_pixel_table()
    assert ("No method is clearly above random at any budget up to 4000 steps, so (d) is "
            "skipped: that is the finding." in page)
    # The skip says how small a gain the evaluation could have seen.
    units = results.load_units("pixel_curves")
    _, lo, hi = campaign.above_random(units["srcp_s0_2000"]["episodes"],
                                      units["random"]["episodes"])
    assert (f"with one seed and {campaign.CURVE_EPISODES} episodes per task, the intervals' "
            f"half-width is "
            f"{(hi - lo) / 2:.1f} points" in page)


def test_a_curve_unit_of_fewer_episodes_is_marked_and_does_not_choose_the_table(
        results_dir):
    """A unit evaluated with fewer episodes than the protocol's (an older record) is queued
    again, marked on the pages, and (d) does not decide on it."""
    _curve_units({(m, b): 30.5 for m in campaign.CURVE_METHODS for b in (2000, 4000)})
    old = results.load_units("pixel_curves")["fb_s0_4000"]
    results.write_unit("pixel_curves", "fb_s0_4000", {
        **old, "eval_episodes": 5, "episodes": {t: v[:5] for t, v in old["episodes"].items()}})
    assert not campaign.curves_complete()
    assert [u.key for u in campaign.pending(["pixel_curves/*"])] == ["pixel_curves/fb_s0_4000"]
    curves, table = results.render_pixel_curves(), results.render_pixel_table()
    assert "| FB | 30.5 | 30.5† |" in curves
    assert (f"{campaign.CURVE_EPISODES} episodes per task (†: still 5, evaluated again from "
            "the model kept at that budget" in curves)
    assert "†" in table and "(d) waits for its budget" in table
    assert (f"| 5 of 6 budgets (1 more to evaluate again with {campaign.CURVE_EPISODES} "
            "episodes) |" in results.render_readme_summary())


def test_a_curve_run_keeps_its_model_at_each_budget_for_the_table(tmp_path):
    folder = tmp_path / "pixel_curves" / "runs" / "srcp_s0"
    folder.mkdir(parents=True)
    (folder / "model.zip").write_text("at 2000")
    kept = campaign.keep_budget_model(folder, 2000)
    (folder / "model.zip").write_text("at 4000")  # the run goes on
    assert kept == campaign.budget_model(folder, 2000) and kept.read_text() == "at 2000"
    assert not [p for p in kept.parent.iterdir() if p.name.startswith(".")]  # no temporary


def test_the_portable_kernels_check_is_its_own_row_and_not_a_cpu_family(results_dir):
    """The float64 check run with kernels every x86-64 CPU has, beside the host's own: the
    page names what was forced, and the README still counts the CPU families it has met."""
    case = {"agent": "srcp", "obs_type": "pixels", "loss_max": 1e-12, "param_max": 4e-10,
            "loss_worst": "", "param_worst": "actor.x", "passed": True}
    common = {"dtype": "float64", "updates": 3, "loss_tol": 1e-6, "param_tol": 1e-6,
              "cases": [case]}
    results.write_unit("equivalence", "float64_AVX2", {**common, "capability": "AVX2"})
    results.write_unit("equivalence", "float64_portable_on_AVX2", {
        **common, "capability": "DEFAULT", "host_capability": "AVX2",
        "kernels": campaign.PORTABLE_KERNELS, "cases": [{**case, "param_max": 6e-10}]})
    page = results.render_equivalence()
    assert "| AVX2 | SRCP | pixels | 1.0e-12 | 4.0e-10 | PASS |" in page
    assert "| portable kernels on AVX2 | SRCP | pixels | 1.0e-12 | 6.0e-10 | PASS |" in page
    assert ("Portable kernels: `ATEN_CPU_CAPABILITY=default`, `MKL_ENABLE_INSTRUCTIONS=SSE4_2`, "
            "`ONEDNN_MAX_CPU_ISA=SSE41`, set before torch loads") in page
    summary = results.render_readme_summary()
    assert ("largest relative difference 4.0e-10 on AVX2, 6.0e-10 on portable kernels on AVX2 "
            "(n = 1 CPU family)") in summary


def test_the_portable_kernels_reach_torch():
    """The unit's settings take effect only before torch loads: a fresh interpreter with
    them dispatches torch's scalar kernels, whatever this CPU's family."""
    import os
    import subprocess

    out = subprocess.run([sys.executable, "-c", "import torch; "
                          "print(torch.backends.cpu.get_cpu_capability())"],
                         env={**os.environ, **campaign.PORTABLE_KERNELS}, capture_output=True,
                         text=True, check=True).stdout.strip()
    assert out == "DEFAULT"


def test_env_throughput_unit_measures_both_sides_and_the_page_renders_the_ratios(results_dir):
    """The throughput unit alternates raw dm_control and our env per round; the page shows
    medians and ours/raw as the median of each round's ratio, and the README its range."""
    import env_throughput

    rows = env_throughput.measure(["walker"], ["fast"], steps=3, rounds=2)
    assert [(r["domain"], r["look"], len(r["raw_fps"]), len(r["ours_fps"])) for r in rows] \
        == [("walker", "fast", 2, 2)]
    assert all(f > 0 for r in rows for f in r["raw_fps"] + r["ours_fps"])
    assert env_throughput.ratio({"raw_fps": [100.0, 50.0, 80.0],
                                 "ours_fps": [110.0, 100.0, 80.0]}) == 1.1
    results.write_unit("env_throughput", "AVX2", {"capability": "AVX2", "gl": "egl", "rows": [
        {"domain": "walker", "look": "default", "steps": 300, "raw_fps": [40.0, 50.0],
         "ours_fps": [44.0, 50.0]},
        {"domain": "walker", "look": "fast", "steps": 300, "raw_fps": [300.0, 300.0],
         "ours_fps": [450.0, 480.0]}]})
    text = results.render_env_throughput()
    assert "**AVX2** (300 steps, 2 rounds alternating raw and ours, MUJOCO_GL=egl)" in text
    assert "| walker | default | 45.0 | 47.0 | 1.05 (1.00–1.10) |" in text
    assert "| walker | fast | 300.0 | 465.0 | 1.55 (1.50–1.60) |" in text
    assert "| 1.05–1.55× (n = 1 CPU family) |" in results.render_readme_summary()
    assert campaign.env_throughput_unit().name == \
        __import__("torch").backends.cpu.get_cpu_capability()


def test_speed_page_pairs_each_round_of_ours_with_the_authors_same_round(results_dir,
                                                                       monkeypatch):
    """The speed unit's ratio is the authors' ms over ours, round by round (the sides ran
    one after the other), its median against the 2× target; without the authors' code the
    unit stops with what to set instead of timing ours alone."""
    def ours(method, batch, rnd, ms):
        return {"method": method, "batch": batch, "round": rnd, "ms_median": ms}

    def theirs(method, batch, rnd, ms):
        return {"method": method, "batch": batch, "round": rnd, "median_ms": ms}

    results.write_unit("speed", "AVX2", {
        "capability": "AVX2", "precision": "fp32", "threads": 1, "steps": 3, "warmup": 1,
        "rounds": 2,
        "ours": [ours("srcp", 64, 0, 100.0), ours("srcp", 64, 1, 200.0),
                 ours("fb", 64, 0, 50.0), ours("fb", 64, 1, 50.0)],
        "authors": [theirs("srcp", 64, 1, 300.0), theirs("srcp", 64, 0, 120.0),
                    theirs("fb", 64, 0, 110.0), theirs("fb", 64, 1, 100.0)]})
    assert results.speed_ratios(results.load_units("speed")["AVX2"]) == {
        ("srcp", 64): [1.2, 1.5], ("fb", 64): [2.2, 2.0]}
    text = results.render_speed()
    assert "| SRCP | 64 | 150 | 210 | 1.35× (1.20–1.50) | not met |" in text
    assert "| FB | 64 | 50 | 105 | 2.10× (2.00–2.20) | met |" in text
    assert "| SRCP 64: 1.35×, FB 64: 2.10× (n = 2 rounds) |" in results.render_readme_summary()
    monkeypatch.delenv("SRCP_AUTHORS_PYTHON", raising=False)
    with pytest.raises(SystemExit, match="set SRCP_AUTHORS_PYTHON and SRCP_AUTHORS_SRC"):
        campaign.speed_unit().run(results_dir)


def test_roofline_page_shares_flops_and_peak_and_the_state_path_pairs_rounds(results_dir):
    """The roofline unit's rate is FLOPs over the median ms against the run's own peak, our
    FLOPs a share of theirs; the state path's SRCP/HILP ratio is taken round by round."""
    peak = {"matmul": 100.0, "conv": 80.0}
    profile = {"device": "cpu", "total_ms": 200.0,
               "ops": [{"op": "aten::mm", "self_ms": 50.0, "calls": 97}]}
    results.write_unit("roofline", "AVX2", {
        "capability": "AVX2", "batch": 64, "threads": 1, "steps": 3,
        "ours": [{"method": "srcp", "batch": 64, "variant": "fp32", "round": 0,
                  "ms_median": 1000.0, "gflop_per_step": 45.0, "peak_gflops": peak,
                  "profile": profile}],
        "authors": [{"method": "srcp", "batch": 64, "round": 0, "median_ms": 2000.0,
                     "gflop_per_step": 50.0}]})
    text = results.render_roofline()
    assert "| srcp | 64 | fp32 | 45.0 / 50.0 | 1000 / 2000 | 45.0 / 25.0 | 45 % / 25 % |" \
        in text
    assert "as a share of the authors': SRCP 90%." in text and "100 GFLOP/s (2048²" in text
    assert "| `aten::mm` | 50.0 ms | 25.0% | 97 |" in text  # the profile's share of the step
    ours = [{"method": m, "round": r, "ms_median": ms, "gflop_per_step": 1.0}
            for m, r, ms in (("srcp", 0, 30.0), ("srcp", 1, 60.0), ("hilp", 0, 10.0),
                             ("hilp", 1, 40.0))]
    results.write_unit("state_path", "AVX2", {"capability": "AVX2", "batch": 256, "threads": 1,
                                              "steps": 10, "rounds": 2, "ours": ours})
    assert results.state_path_ratios(results.load_units("state_path")["AVX2"], "srcp") == \
        [3.0, 1.5]
    states = results.render_state_path()
    assert "| SRCP | 45 | 1.00 | 2.25 (1.50–3.00) |" in states
    assert "SRCP's step is 2.25× HILP's: the ≤ 1.5× target is not met." in states
    summary = results.render_readme_summary()
    assert "(pixels, batch 64, AVX2) | SRCP 90% |" in summary
    assert "target ≤ 1.5×) | 2.25× (not met; n = 2 rounds) |" in summary


def test_bf16_gate_pairs_each_seed_with_the_fp32_run_of_its_own_unit(results_dir):
    """bf16 is judged against the fp32 run of the same unit (machine, data, seed): SRCP a
    steady 5 below on every seed is "bf16 lower" although the seeds' spread dwarfs 5; HILP's
    differences of both signs are not; a confirmation run of the same seed is not used."""
    tasks = ("stand", "walk", "run", "flip")
    for seed, base in enumerate((40.0, 90.0, 60.0)):
        results.write_unit("stability", f"confirm_srcp_s{seed}_3000", {
            "arm": "srcp", "seed": seed, "steps": 3000, "returns": {t: 0.0 for t in tasks}})
        for method, gap in (("srcp", -5.0), ("hilp", (-3.0, 4.0, -1.0)[seed])):
            results.write_unit("bf16_gate", f"{method}_s{seed}", {
                "method": method, "seed": seed, "steps": 3000, "precisions": {
                    "fp32": {"returns": {t: base for t in tasks}, "train_seconds": 20.0},
                    "bf16": {"returns": {t: base + gap for t in tasks},
                             "train_seconds": 10.0 + seed}}})
    text = results.render_bf16_gate()
    assert "| SRCP | 63.3 [40.0, 90.0] | 58.3 [35.0, 85.0] | -5.0 [-5.0, -5.0] | 3 | " \
        "bf16 lower | 0.55× |" in text
    assert "| HILP |" in text and "| 3 | no loss found |" in text and "| FB |" not in text
    assert "SRCP -5.0 [-5.0, -5.0] (bf16 lower; n = 3)" in results.render_readme_summary()
    unit = campaign.bf16_gate_unit("srcp", 0)
    assert unit.needs == "native_bf16" and campaign.GATE_PRECISIONS == ("fp32", "bf16")


def test_model_size_page_gives_mib_with_and_without_the_optimisers(results_dir):
    results.write_unit("model_size", "pixels", {"observations": "walker pixels", "rows": [
        {"method": "srcp", "file_bytes": 290 * 2**20, "inference_file_bytes": 111 * 2**20,
         "network_bytes": 110 * 2**20, "file_save_s": 0.6, "inference_file_save_s": 0.2}]})
    assert "| SRCP | 290 | 111 | 110 | 0.6 / 0.2 |" in results.render_model_size()
    assert "SRCP 290 (111 with `include_optimizer=False`)" in results.render_readme_summary()


def test_compile_page_pairs_compiled_and_eager_round_by_round(results_dir):
    def row(variant, rnd, ms, first=0.1):
        return {"method": "srcp", "batch": 64, "variant": variant, "round": rnd,
                "ms_median": ms, "first_step_s": first}

    rows = [row("fp32", 0, 100.0), row("fp32+compile", 0, 90.0, 20.0),
            row("fp32", 1, 200.0), row("fp32+compile", 1, 220.0, 30.0)]
    results.write_unit("compile", "AVX2", {"capability": "AVX2", "threads": 1, "rounds": 2,
                                           "ours": {"pixels": rows}})
    # compiled/eager per round: 0.9 and 1.1; the first compiled step is the compile
    assert "| pixels | SRCP | 64 | 150 | 155 | 1.00 (0.90–1.10) | 25 |" in \
        results.render_compile()


def test_methods_page_ranks_every_preset_beside_the_confirmations_runs(results_dir):
    """The every-method table joins the presets' units with the confirmation's SRCP, HILP
    and FB and the random-action units of the same seeds, best average first, and says
    which presets have not landed."""
    tasks = ("stand", "walk", "run", "flip")
    for seed in campaign.PRESET_SEEDS:
        for arm, value in (("srcp", 50.0), ("fb", 90.0)):
            results.write_unit("stability", f"confirm_{arm}_s{seed}_3000", {
                "arm": arm, "seed": seed, "steps": 3000, "returns": {t: value for t in tasks},
                "train_seconds_this_unit": 100.0})
        results.write_unit("stability", f"confirm_srcp_s{seed}_8000", {  # another budget
            "arm": "srcp", "seed": seed, "steps": 8000, "returns": {t: 0.0 for t in tasks}})
        results.write_unit("stability", f"random_s{seed}", {
            "arm": "random", "seed": seed, "returns": {t: 60.0 for t in tasks}})
        results.write_unit("methods", f"sf_fdm_s{seed}", {
            "method": "sf_fdm", "seed": seed, "steps": 3000,
            "returns": {t: 70.0 + seed for t in tasks}, "train_seconds": 30.0})
    text = results.render_methods()
    rows = [r for r in text.splitlines() if r.startswith("| `") or r.startswith("| random")]
    assert [r.split(" | ")[0] for r in rows] == ["| `fb`", "| `sf_fdm`", "| random actions",
                                                  "| `srcp`"]
    assert ("| `sf_fdm` | SF-FDM | 71.0 ± 0.8 | 71.0 ± 0.8 | 71.0 ± 0.8 | 71.0 ± 0.8 | "
            "71.0 (70.0–72.0) | 0.00 | 3 | 30 |") in text
    assert "| `srcp` | SRCP | 50.0 ± 0.0" in text and "| 3 | 100 |" in text
    assert "Queued, no seed landed yet: `hilp`, `sf_lap`" in text
    assert "| 3 of 24 runs (1 presets); the ranking" in results.render_readme_summary()


def _screen_choosing_phi_lr() -> None:
    """Screen units after which the confirmation takes phi_lr alone (SRCP returns most;
    phi_lr is the best-returning variant that ends with lower φ and ψ losses)."""
    import stability

    _write_screen({"srcp": 90.0, "std_floor": 20.0, "phi_tau": 60.0, "phi_lr": 30.0,
                   "phi_input_norm": 10.0},
                  {"srcp": (3.5, 12.0), "std_floor": (9.0, 99.0), "phi_tau": (10.0, 160.0),
                   "phi_lr": (1.4, 7.0), "phi_input_norm": (9.0, 99.0)})
    assert stability.confirm_arms() == ["phi_lr", "srcp", "hilp", "fb"]


@pytest.mark.parametrize("gains", [(5.0, 6.0, 4.0, 7.0, 5.0), (5.0, -6.0, 4.0, -7.0, 5.0)])
def test_a_variant_the_confirmation_supports_joins_the_pixel_curves(results_dir, gains):
    """The rule fixed before the 8000-step results: a variant whose paired gain over SRCP
    has an interval above 0 and whose φ and ψ end below SRCP's is the curves' fourth arm
    (SRCP with its setting); otherwise the page says no variant helped."""
    import stability

    _screen_choosing_phi_lr()
    tasks = ("flip", "run", "stand", "walk")
    for seed, gain in enumerate(gains):
        for arm, value, losses in (("srcp", 50.0, (3.0, 12.0)), ("phi_lr", 50.0 + gain,
                                                                  (1.0, 6.0))):
            if (arm, seed) == ("phi_lr", 4):
                assert stability.confirmation_verdict() is None  # a seed is missing
            results.write_unit("stability", f"confirm_{arm}_s{seed}_8000", {
                "arm": arm, "seed": seed, "steps": 8000, "returns": {t: value for t in tasks},
                "final_losses": {"phi_loss": losses[0], "sf_loss": losses[1]}})
    verdict = stability.confirmation_verdict()
    supported = all(g > 0 for g in gains)
    assert verdict["variants"]["phi_lr"]["bounded"]
    assert verdict["supported"] == ("phi_lr" if supported else None)
    curves = [u.name for u in campaign.all_units() if u.benchmark == "pixel_curves"]
    assert ("phi_lr_s0_2000" in curves) is supported
    assert campaign.curve_plan() == campaign.curve_plan(campaign.CURVE_METHODS)  # (d)'s
    text = results.render_stability_confirm()
    assert "At 8000 steps, phi_lr − SRCP paired by seed: " in text
    assert ("**Verdict: `phi_lr` keeps φ and ψ below SRCP's" in text) is supported
    assert ("**Verdict: no variant helped**" in text) is not supported
    summary = results.render_readme_summary()
    assert "; confirmation at 8000 steps: `phi_lr` − SRCP " in summary
    assert ("**`phi_lr` helps** (joins the pixel curves)" in summary) is supported
    assert ("**no variant helped**" in summary) is not supported
    from zero_shot_small import RECORDED_SETTINGS

    cfg = campaign._curve_config(Path("data"), "phi_lr", 0, 2000)
    assert (cfg.method, cfg.hyperparameters) == ("srcp", {**RECORDED_SETTINGS,
                                                          "phi_lr_scale": 1.0})
    # The curves' recorded timing (the default before), not today's default.
    assert campaign._curve_config(Path("data"), "hilp", 0, 2000).hyperparameters == {
        "phi_targets_in_loss": False}


def test_soak_page_reports_growth_after_the_warmup_against_its_bound(results_dir,
                                                                     monkeypatch):
    results.write_unit("soak", "AVX2", {
        "steps": 3000, "every": 1000, "warmup": 1000, "batch_size": 16,
        "curve": [[0, 300.0], [1000, 500.0], [2000, 510.0], [3000, 505.0]],
        "growth_after_warmup": 0.02, "max_growth": 0.05, "losses_finite": True, "ok": True,
        "capability": "AVX2"})
    draw_into(results_dir.parent, monkeypatch)
    text = results.render_soak()
    assert ("- **AVX2**: RSS 500 MiB after the 1000-step warm-up, 505 MiB at step 3000; "
            "largest growth after it **+2.00%** (bound 5%); every loss finite: yes; "
            "passes.") in text
    assert (results_dir.parent / "docs/benchmarks/soak.png").stat().st_size
    assert ("| resident memory over 3000 tiny SRCP pixel steps (AVX2) | +2.00% after the "
            "warm-up (bound 5%), losses finite |") in results.render_readme_summary()
    assert campaign.soak_unit().name == __import__("torch").backends.cpu.get_cpu_capability()


def test_same_batches_holds_only_when_the_first_update_matches_the_fp32_twin():
    """An ours-only pixel run pairs with the fp32 twin only if its first fp32 update logs the
    twin's first row to float32 rounding; other data (another machine) shows as far more."""
    twin = {"unit": "srcp_s0", "losses_at": {"ours": {"1": {"phi_loss": 1.0, "sf_loss": 0.5}}}}
    same = campaign.same_batches({"phi_loss": 1.0 + 3e-6, "sf_loss": 0.5}, twin)
    assert same["holds"] and same["fp32_unit"] == "srcp_s0" and same["max_rel"] < 1e-5
    other = campaign.same_batches({"phi_loss": 1.02, "sf_loss": 0.5}, twin)
    assert not other["holds"] and abs(other["max_rel"] - 0.02) < 1e-9
    assert not campaign.same_batches({"phi_loss": 1.0}, None)["holds"]


def _pixel_twin(seed, ours, phi, side="ours", theirs=50.0):
    losses = {"1000": {"phi_loss": phi, "sf_loss": 2.0 * phi}}
    return {"seed": seed, "steps": 1000, "ours": {"stand": ours, "walk": ours},
            "theirs": {"stand": theirs, "walk": theirs},
            "losses_at": {side: losses, "theirs": losses}}


@pytest.mark.parametrize("gap, bf16_phi, verdict", [
    (+1.0, 20.0, "holds"),
    (-6.0, 20.0, "does not hold: bf16 − fp32's interval lies below 0"),
    (+1.0, 90.0, "does not hold: bf16's mean φ loss 90 is outside the fp32 runs' 10–40; "
                 "bf16's mean ψ loss 180 is outside the fp32 runs' 20–80")])
def test_the_bf16_pixel_rule_needs_every_seed_no_loss_and_losses_in_fp32s_range(
        results_dir, gap, bf16_phi, verdict):
    """bf16 holds on pixels only with all three seeds paired, no paired loss in returns and
    its φ and ψ losses inside the fp32 twins' range."""
    fp32 = [_pixel_twin(s, 50.0 + 10 * s, phi) for s, phi in enumerate((10.0, 25.0, 40.0))]
    bf16 = {s: _pixel_twin(s, 50.0 + 10 * s + gap - (s == 1) * 0.5 * abs(gap), bf16_phi,
                           "ours_bf16") for s in range(3)}
    assert results.bf16_pixels_verdict(fp32, bf16) == verdict
    assert results.bf16_pixels_verdict(fp32, {0: bf16[0]}).startswith("not decided yet")
    for u in fp32:
        results.write_unit("twin_pixels", f"srcp_s{u['seed']}", u)
    for seed, u in bf16.items():
        results.write_unit("twin_pixels", f"srcp_bf16_s{seed}", {**u, "precision": "bf16"})
    assert f"(n = 3 seeds); bf16 on pixels {verdict} |" in results.render_readme_summary()


def test_the_curves_interval_is_the_task_averages_normal_interval():
    # Two tasks, each 4 episodes: the average of the task means, and 1.96 × its standard
    # error (each task's sample variance over its episodes, the tasks independent).
    episodes = {"stand": [1.0, 3.0, 5.0, 7.0], "walk": [2.0, 2.0, 2.0, 2.0]}
    mean, half = results._average_and_half_width(episodes)
    assert mean == 3.0
    assert half == pytest.approx(1.96 * np.sqrt(np.var([1, 3, 5, 7], ddof=1) / 4) / 2)
    assert results._average_and_half_width({"walk": [2.0, 2.0]})[1] == 0.0


def test_the_curves_rank_the_methods_at_each_budget_beside_the_papers_order():
    def unit(avg):
        return {"returns": {"stand": avg, "walk": avg}}

    runs = {"srcp_s0_2000": unit(60.0), "hilp_s0_2000": unit(80.0), "fb_s0_2000": unit(70.0),
            "srcp_s0_4000": unit(90.0), "hilp_s0_4000": unit(80.0), "fb_s0_4000": unit(70.0),
            "srcp_s0_6000": unit(90.0)}
    said = results._curve_order(runs, [2000, 4000, 6000], ("srcp", "hilp", "fb"))
    assert said == ("Ranked by the average (seed 0 only; the paper's order is SRCP > HILP > "
                    "FB): 2000 steps: HILP > FB > SRCP; 4000 steps: SRCP > HILP > FB (the "
                    "paper's order).")
