"""Benchmark results as files, and the pages rendered from them.

A *unit* is one run (a benchmark, a method, a seed, a budget). When it finishes it writes
``benchmarks/results/<benchmark>/<unit>.json``, which is committed. The tables of
``docs/benchmarks/`` (and of the READMEs they include) sit between markers::

    <!-- results: twin_states -->
    ...rendered, never typed...
    <!-- /results -->

and are rendered from those files by ``python benchmarks/results.py``; ``--check`` exits 1
when a page differs from what it would render (``tests/benchmarks/test_results_pages.py``).
"""

from __future__ import annotations

import argparse
import datetime
import json
import re
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
RESULTS = HERE / "results"
#: The files whose marked blocks are rendered.
PAGES = [REPO / "benchmarks" / "twin" / "README.md", REPO / "docs" / "benchmarks" / "pixels.md",
         REPO / "docs" / "benchmarks" / "stability.md"]
BLOCK = re.compile(r"(<!-- results: (?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- /results -->)",
                   re.S)


# --- unit files -------------------------------------------------------------------------

def commit_record() -> dict[str, Any]:
    """The commit the unit ran on, and whether the tree had uncommitted changes."""
    def git(*a: str) -> str:
        return subprocess.run(["git", *a], cwd=REPO, capture_output=True, text=True,
                              check=False).stdout.strip()

    return {"commit": git("rev-parse", "HEAD") or None,
            "dirty": bool(git("status", "--porcelain", "--untracked-files=no"))}


def unit_path(benchmark: str, unit: str) -> Path:
    return RESULTS / benchmark / f"{unit}.json"


def shown(path: Path) -> str:
    """``path`` relative to the repository where it is inside it."""
    try:
        return str(path.resolve().relative_to(REPO))
    except ValueError:
        return str(path)


def write_unit(benchmark: str, unit: str, record: dict[str, Any]) -> Path:
    """Write one unit's result file (atomically), with its machine and commit."""
    from srcp_gym.atomic import write_text_atomic
    from srcp_sb3.common.hardware import machine

    record = {"benchmark": benchmark, "unit": unit, **record}
    record.setdefault("machine", machine())
    record.setdefault("git", commit_record())
    record.setdefault("finished", datetime.datetime.now(datetime.timezone.utc)
                      .isoformat(timespec="seconds"))
    path = unit_path(benchmark, unit)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, json.dumps(record, indent=1, sort_keys=True, default=float) + "\n")
    return path


def load_units(benchmark: str) -> dict[str, dict[str, Any]]:
    """Every committed unit of ``benchmark``, by unit name."""
    folder = RESULTS / benchmark
    return {p.stem: json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))}


def commit_unit(path: Path, tries: int = 5) -> bool:
    """``git commit`` of that one file, with the pages re-rendered from it; a page with
    uncommitted edits of someone else's is left alone (render it by hand)."""
    def git(*a: str) -> subprocess.CompletedProcess:
        return subprocess.run(["git", *a], cwd=REPO, capture_output=True, text=True,
                              check=False)

    rel = [str(path.resolve().relative_to(REPO))]
    edited = [p for p in PAGES if p.exists() and git("diff", "--quiet", "HEAD", "--",
                                                     str(p)).returncode != 0]
    rendered = render_pages(skip=edited)
    rel += [str(p.relative_to(REPO)) for p in rendered]
    for page in edited:
        print(f"{shown(page)} has uncommitted edits: not re-rendered", file=sys.stderr)
    for attempt in range(tries):
        if git("add", "--", *rel).returncode == 0 and git(
                "commit", "-q", "-m", f"results: {rel[0]}", "--", *rel).returncode == 0:
            return True
        time.sleep(2 + 3 * attempt)  # another git process held the index lock
    print(f"could not commit {' '.join(rel)}: commit them by hand", file=sys.stderr)
    return False


# --- statistics and shared pieces of the renderers ---------------------------------------

def mean_ci(values: Any) -> str:
    """``mean [lo, hi]``: the mean and its 95% percentile bootstrap interval."""
    from srcp_sb3.statistics import bootstrap_ci

    v = np.asarray(values, float)
    if v.size < 2:
        return f"{v.mean():.1f} (n = 1, no interval)"
    lo, hi = bootstrap_ci(v)
    return f"{v.mean():.1f} [{lo:.1f}, {hi:.1f}]"


def machines_of(units: list[dict[str, Any]]) -> str:
    from srcp_sb3.common.hardware import machines_summary

    return "Machines:\n" + "\n".join(machines_summary([u.get("machine") for u in units]))


def commits_of(units: list[dict[str, Any]]) -> str:
    commits = sorted({(u.get("git") or {}).get("commit") or "unknown" for u in units})
    return "Commits: " + ", ".join(c[:10] for c in commits)


# --- the renderers ------------------------------------------------------------------------

TWIN_METHODS = ("srcp", "hilp", "fb")


def render_twin_states() -> str:
    """Per method: both sides' mean over seeds of the 4-task average with its 95% bootstrap
    CI, and the paired difference ours − authors' (same seed: same batches and weights)."""
    from srcp_sb3.statistics import bootstrap_ci

    units = load_units("twin_states")
    if not units:
        return "No unit has finished yet: `python benchmarks/campaign.py` runs them.\n"
    lines = ["| method | seeds | ours | authors' | paired ours − authors' | CI contains 0 |",
             "| --- | --- | --- | --- | --- | --- |"]
    per_task = ["", "Per task, mean over seeds (ours / authors'):", "",
                "| method | " + " | ".join(_tasks(units)) + " |",
                "|" + " --- |" * (len(_tasks(units)) + 1)]
    for method in TWIN_METHODS:
        done = sorted((u for u in units.values() if u["method"] == method),
                      key=lambda u: u["seed"])
        if not done:
            continue
        tasks = _tasks(units)
        ours = np.array([np.mean([u["ours"][t] for t in tasks]) for u in done])
        theirs = np.array([np.mean([u["theirs"][t] for t in tasks]) for u in done])
        diff = ours - theirs
        if len(done) > 1:
            lo, hi = bootstrap_ci(diff)
            paired = f"{diff.mean():+.1f} [{lo:+.1f}, {hi:+.1f}]"
            zero = "yes" if lo <= 0 <= hi else "**no**"
        else:
            paired, zero = f"{diff.mean():+.1f} (n = 1)", "n/a"
        lines.append(f"| {method.upper()} | {', '.join(str(u['seed']) for u in done)} | "
                     f"{mean_ci(ours)} | {mean_ci(theirs)} | {paired} | {zero} |")
        cells = [f"{np.mean([u['ours'][t] for u in done]):.1f} / "
                 f"{np.mean([u['theirs'][t] for u in done]):.1f}" for t in tasks]
        per_task.append(f"| {method.upper()} | " + " | ".join(cells) + " |")
    first = next(iter(units.values()))
    setting = (f"{first['steps']} steps at batch {first['batch_size']}, width {first['width']}, "
               f"{first['eval_episodes']} episodes per task, z from "
               f"{first['inference_transitions']} labelled transitions")
    return "\n".join([f"Average return over the 4 walker tasks ({setting}); mean over seeds "
                      "with its 95% bootstrap CI:", "", *lines, *per_task, "",
                      machines_of(list(units.values())), "", commits_of(list(units.values())),
                      ""])


def _tasks(units: dict[str, dict[str, Any]]) -> list[str]:
    return sorted(next(iter(units.values()))["ours"])


def render_equivalence() -> str:
    """One row per agent, observation and CPU family of the float64 step check."""
    units = load_units("equivalence")
    if not units:
        return "No unit has finished yet: `python benchmarks/campaign.py` runs them.\n"
    first = next(iter(units.values()))
    lines = [f"float64, {first['updates']} updates; pass: every loss ≤ {first['loss_tol']:g} "
             f"and every parameter tensor ≤ {first['param_tol']:g} (relative):", "",
             "| CPU family (torch capability) | agent | obs | max loss rel | max param rel | "
             "result | worst parameter |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for unit in units.values():
        for c in unit["cases"]:
            lines.append(f"| {unit['capability']} | {c['agent'].upper()} | {c['obs_type']} | "
                         f"{c['loss_max']:.1e} | {c['param_max']:.1e} | "
                         f"{'PASS' if c['passed'] else '**FAIL**'} | `{c['param_worst']}` |")
    return "\n".join([*lines, "", machines_of(list(units.values())), "",
                      commits_of(list(units.values())), ""])


RENDERERS: dict[str, Callable[[], str]] = {"twin_states": render_twin_states,
                                            "equivalence": render_equivalence}


def render_page(text: str) -> str:
    def replace(m: re.Match) -> str:
        name = m["name"]
        if name not in RENDERERS:
            raise SystemExit(f"unknown results block {name!r}; known: {sorted(RENDERERS)}")
        return m.group(1) + RENDERERS[name]() + m.group(4)

    return BLOCK.sub(replace, text)


def render_pages(check: bool = False, skip: list[Path] = ()) -> list[Path]:
    """Render every page's blocks; the pages that changed (with ``check``: that would)."""
    from srcp_gym.atomic import write_text_atomic

    changed = []
    for page in PAGES:
        if not page.exists() or page in skip:
            continue
        old = page.read_text()
        new = render_page(old)
        if new != old:
            changed.append(page)
            if not check:
                write_text_atomic(page, new)
    return changed


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--check", action="store_true",
                   help="write nothing; exit 1 if a page differs from its rendering")
    args = p.parse_args(argv)
    changed = render_pages(check=args.check)
    for page in changed:
        print(f"{'differs' if args.check else 'rendered'}: {shown(page)}")
    if args.check and changed:
        raise SystemExit("pages differ from benchmarks/results/: run "
                         "`python benchmarks/results.py` and commit them")


if __name__ == "__main__":
    main()
