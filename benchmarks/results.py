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
PAGES = [REPO / "README.md", REPO / "benchmarks" / "twin" / "README.md",
         REPO / "docs" / "benchmarks" / "pixels.md", REPO / "docs" / "benchmarks" / "stability.md",
         REPO / "docs" / "benchmarks" / "zero-shot-small.md",
         REPO / "docs" / "benchmarks" / "env-throughput.md",
         REPO / "docs" / "benchmarks" / "speed.md",
         REPO / "docs" / "benchmarks" / "methods.md",
         REPO / "docs" / "benchmarks" / "soak.md",
         REPO / "docs" / "benchmarks" / "exploration.md", REPO / "docs" / "agent.md"]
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


def stale_git_lock(older_than_s: float = 60.0) -> Path | None:
    """``.git/index.lock`` left by a git killed mid-commit (a session's end), or None: with
    it there, every commit of a unit would fail."""
    lock = REPO / ".git" / "index.lock"
    try:
        age = time.time() - lock.stat().st_mtime
    except OSError:
        return None
    return lock if age > older_than_s else None


def commit_unit(path: Path, tries: int = 5) -> bool:
    """``git commit`` of that one file, with the pages re-rendered from it; a page with
    uncommitted edits of someone else's is left alone (render it by hand)."""
    def git(*a: str) -> subprocess.CompletedProcess:
        return subprocess.run(["git", *a], cwd=REPO, capture_output=True, text=True,
                              check=False)

    rel = [str(path.resolve().relative_to(REPO))]
    edited = [p for p in PAGES if p.exists() and git("diff", "--quiet", "HEAD", "--",
                                                     str(p)).returncode != 0]
    # In a fresh process: the code on disk now, not what a long campaign started with; a
    # renderer's failure must not stop the queue or lose the unit.
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--skip",
                           *map(str, edited)], cwd=REPO, capture_output=True, text=True,
                          check=False)
    if proc.returncode != 0:
        print(f"rendering failed: committing {rel[0]} alone\n{proc.stderr[-2000:]}",
              file=sys.stderr)
    rel += [line.split(": ", 1)[1] for line in proc.stdout.splitlines()
            if line.startswith("rendered: ")]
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

#: Set by :func:`render_pages`: whether renderers draw their figures (not with ``--check``),
#: and the figures drawn, so that a landing unit commits them with its pages.
_DRAW = {"on": True}
FIGURES: list[Path] = []


def figure_path(name: str, folder: str = "docs/benchmarks") -> Path | None:
    """Where a renderer draws figure ``name`` (beside the page that shows it, ``folder``);
    None: draw nothing."""
    if not _DRAW["on"]:
        return None
    path = REPO / folder / name
    FIGURES.append(path)
    return path

#: Fewest values for a bootstrap interval: of two values it is just their range.
MIN_CI = 3


def mean_ci(values: Any) -> str:
    """``mean [lo, hi]``: the mean and its 95% percentile bootstrap interval; below
    :data:`MIN_CI` values only the mean (the caller states n)."""
    from srcp_sb3.statistics import bootstrap_ci

    v = np.asarray(values, float)
    if v.size < MIN_CI:
        return f"{v.mean():.1f}"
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
        if len(done) >= MIN_CI:
            lo, hi = bootstrap_ci(diff)
            paired = f"{diff.mean():+.1f} [{lo:+.1f}, {hi:+.1f}]"
            zero = "yes" if lo <= 0 <= hi else "**no**"
        else:
            paired, zero = f"{diff.mean():+.1f}", f"n = {len(done)}: no interval yet"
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


def _walker_tasks(returns: dict[str, float]) -> list[str]:
    """The tasks of ``returns`` in the walker domain's order (stand, walk, run, flip)."""
    import srcp_gym

    return [t for t in srcp_gym.DOMAINS["walker"].tasks if t in returns]


def _avg(returns: dict[str, float]) -> float:
    return float(np.mean(list(returns.values())))


def _cosine(a: Any, b: Any) -> float:
    a, b = np.ravel(a), np.ravel(b)
    return float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))


def _diff_cell(values: list[float]) -> str:
    v = np.asarray(values, float)
    if v.size < MIN_CI:
        return f"{v.mean():+.1f} (n = {v.size})" if v.size else "—"
    from srcp_sb3.statistics import bootstrap_ci

    lo, hi = bootstrap_ci(v)
    return f"{v.mean():+.1f} [{lo:+.1f}, {hi:+.1f}] (n = {v.size})"


def gap_against_controls(method: str) -> dict[str, float] | None:
    """Under "theirs is one more perturbation of the same training", ours − authors'
    spreads like the control cells' differences from ours (mean 0): their RMS, the gaps' own
    RMS (a wider spread says the authors' code moves training more than a perturbation of
    ours does, whatever the mean), and the mean gap in standard errors of the controls' RMS.
    None below two control differences."""
    twins, control, timed = (load_units(b) for b in ("twin_states", "twin_control",
                                                     "twin_timing"))
    keys = sorted(k for k in twins if twins[k]["method"] == method)
    perturbed = [_avg(units[k]["ours"]) - _avg(twins[k]["ours"])
                 for units in (control, timed) for k in keys if k in units]
    if len(perturbed) < 2 or not keys:
        return None
    gap = [_avg(twins[k]["ours"]) - _avg(twins[k]["theirs"]) for k in keys]
    rms = float(np.sqrt(np.mean(np.square(perturbed))))
    return {"rms": rms, "n_controls": len(perturbed),
            "gap_rms": float(np.sqrt(np.mean(np.square(gap)))), "n_gaps": len(gap),
            "se": float(np.mean(gap) / (rms / np.sqrt(len(gap))))}


def render_twin_why() -> str:
    """Where a paired gap comes from: each side's code with each side's trained weights
    (``twin_cross``), and ours retrained with another random stream (``twin_control``)."""
    twins, cross, control, timed, weights_units = (load_units(b) for b in (
        "twin_states", "twin_cross", "twin_control", "twin_timing", "twin_weights"))
    if not cross and not control:
        return "No unit has finished yet: `python benchmarks/campaign.py` runs them.\n"
    lines = ["| method | ours − authors' as trained | same weights: our code − theirs | "
             "skill cosine, same weights (min) | our code: our weights − theirs | "
             "ours − ours with another stream | ours with the authors' target timing − "
             "ours / − authors' | RMS per seed: ours − authors' / controls; mean gap in the "
             "controls' SEs | "
             "trained weights: ‖ours − X‖ / ‖ours‖, X = authors' / another stream / timing |",
             "|" + " --- |" * 9]
    for method in TWIN_METHODS:
        keys = sorted(k for k in twins if twins[k]["method"] == method)
        if not keys:
            continue
        gap = [_avg(twins[k]["ours"]) - _avg(twins[k]["theirs"]) for k in keys]
        code, weights, cosines = [], [], []
        for k in (k for k in keys if k in cross):
            c = {name: _avg(v["returns"]) for name, v in cross[k]["cells"].items()}
            code += [c["ours_code_theirs_weights"] - c["theirs_code_theirs_weights"],
                     c["ours_code_ours_weights"] - c["theirs_code_ours_weights"]]
            weights.append(c["ours_code_ours_weights"] - c["ours_code_theirs_weights"])
            skills = {name: v["skills"] for name, v in cross[k]["cells"].items()}
            for w in ("ours", "theirs"):
                cosines += [_cosine(skills[f"ours_code_{w}_weights"][t],
                                    skills[f"theirs_code_{w}_weights"][t])
                            for t in skills[f"ours_code_{w}_weights"]]
        stream = [_avg(control[k]["ours"]) - _avg(twins[k]["ours"]) for k in keys
                  if k in control]
        timed_keys = [k for k in keys if k in timed]
        timing = " / ".join(_diff_cell([_avg(timed[k]["ours"]) - _avg(twins[k][side])
                                        for k in timed_keys])
                            for side in ("ours", "theirs")) if timed_keys else "—"
        test = gap_against_controls(method)
        noise = (f"{test['gap_rms']:.1f} / {test['rms']:.1f} (n = {test['n_gaps']} / "
                 f"{test['n_controls']}); {test['se']:+.1f} SE" if test else "—")
        lines.append(f"| {method.upper()} | {_diff_cell(gap)} | "
                     + (f"{np.mean(code):+.2f} (max abs {np.max(np.abs(code)):.2f}, "
                        f"n = {len(code)})" if code else "—")
                     + f" | {f'{min(cosines):.4f}' if cosines else '—'} | "
                     f"{_diff_cell(weights)} | {_diff_cell(stream)} | {timing} | {noise} | "
                     f"{_distance_cell([weights_units[k] for k in keys if k in weights_units])}"
                     " |")
    units = [*cross.values(), *control.values(), *timed.values()]
    path = figure_path("twin_why.png", "benchmarks/twin")
    if path is not None:
        _plot_twin_why(twins, control, timed, path)
    return "\n".join([
        "Average return over the 4 walker tasks, differences per seed: mean [95% bootstrap "
        "CI]. *Same weights* evaluates one trained network with each side's evaluation code "
        "(skill inference and acting), for both sides' networks; *another stream* retrains "
        "ours on the same batches from the same initial weights with only its random draws "
        "changed; *the authors' target timing* retrains ours with the same draws, its HILP "
        "φ targets moved before the optimiser step as the authors' code moves them (FB has "
        "no such targets). The RMS column takes the controls' differences (both kinds) "
        "as the spread a perturbation of our own training makes, sets the gaps' own spread "
        "beside it, and says how many standard errors of the controls' spread the mean gap "
        "ours − authors' is:", "",
        "![per seed: the authors', ours, ours with another stream, ours with the authors' "
        "target timing](twin_why.png)", "", *lines, "", machines_of(units), "",
        commits_of(units), ""])


def _distance_cell(units: list[dict[str, Any]]) -> str:
    """Mean over seeds and networks of each relative distance; the feature learner apart
    when ours does not move with the stream (HILP's φ draws no random numbers)."""
    if not units:
        return "—"
    cells = []
    for name in ("authors", "stream", "authors_timing"):
        per = [u["relative_distance"].get(name) for u in units]
        if any(p is None for p in per):
            cells.append("—")
            continue
        cells.append(f"{np.mean([np.mean(list(p.values())) for p in per]):.3f}")
    phi = "representation.features"
    extra = ""
    if all(phi in u["relative_distance"]["authors"] and "stream" in u["relative_distance"]
           for u in units):
        a, b = (np.mean([u["relative_distance"][x][phi] for u in units])
                for x in ("authors", "stream"))
        extra = f" (φ alone: {a:.3f} / {b:.3f})"
    return " / ".join(cells) + f"{extra} (n = {len(units)})"


def _plot_twin_why(twins: dict[str, dict[str, Any]], control: dict[str, dict[str, Any]],
                   timed: dict[str, dict[str, Any]], path: Path) -> None:
    """Per method and seed, the 4-task average of each retraining: does ours − authors'
    stand out from what another stream or the target timing alone move?"""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from srcp_gym.atomic import save_figure

    fig, axes = plt.subplots(1, len(TWIN_METHODS), figsize=(4.2 * len(TWIN_METHODS), 3.4))
    arms = (("the authors'", twins, "theirs", "tab:orange", "o", -0.15),
            ("ours", twins, "ours", "tab:blue", "o", -0.05),
            ("ours, another stream", control, "ours", "tab:blue", "^", 0.05),
            ("ours, authors' target timing", timed, "ours", "tab:green", "s", 0.15))
    for ax, method in zip(axes, TWIN_METHODS, strict=True):
        for label, units, side, color, marker, dx in arms:
            pts = sorted((u["seed"], _avg(u[side])) for u in units.values()
                         if u["method"] == method and side in u)
            if pts:
                x, y = zip(*pts, strict=True)
                ax.scatter(np.array(x) + dx, y, color=color, marker=marker, s=28,
                           facecolors="none" if marker != "o" else color, label=label)
        ax.set_title(method.upper(), fontsize=10)
        ax.set_xlabel("seed (same batches and initial weights)", fontsize=8)
        ax.set_ylabel("average return, 4 walker tasks", fontsize=8)
        ax.grid(alpha=0.3)
    handles = {h.get_label(): h for ax in axes for h in ax.collections}
    fig.legend(list(handles.values()), list(handles), loc="upper center", ncol=4, fontsize=8)
    fig.tight_layout(rect=(0, 0, 1, 0.9))
    save_figure(fig, path, dpi=80)  # closes it


def _tasks(units: dict[str, dict[str, Any]]) -> list[str]:
    return sorted(next(iter(units.values()))["ours"])


def kernel_family(unit: dict[str, Any]) -> str:
    """A float64 check's CPU family, or the portable kernels it forced on its host."""
    if "kernels" not in unit:
        return unit["capability"]
    return f"portable kernels on {unit['host_capability']}"


def render_equivalence() -> str:
    """One row per agent, observation and CPU family (or forced kernels) of the float64
    step check."""
    units = load_units("equivalence")
    if not units:
        return "No unit has finished yet: `python benchmarks/campaign.py` runs them.\n"
    first = next(iter(units.values()))
    lines = [f"float64, {first['updates']} updates; pass: every loss ≤ {first['loss_tol']:g} "
             f"and every parameter tensor ≤ {first['param_tol']:g} (relative):", "",
             "| CPU family (torch capability) | agent | obs | max loss rel | max param rel | "
             "result | worst parameter |", "| --- | --- | --- | --- | --- | --- | --- |"]
    forced = {", ".join(f"`{k}={v}`" for k, v in u["kernels"].items())
              for u in units.values() if "kernels" in u}
    for unit in units.values():
        for c in unit["cases"]:
            lines.append(f"| {kernel_family(unit)} | {c['agent'].upper()} | {c['obs_type']} | "
                         f"{c['loss_max']:.1e} | {c['param_max']:.1e} | "
                         f"{'PASS' if c['passed'] else '**FAIL**'} | `{c['param_worst']}` |")
    notes = [f"Portable kernels: {k}, set before torch loads, on both sides (torch then "
             "reports capability DEFAULT)." for k in sorted(forced)]
    return "\n".join([*lines, "", *notes, *([""] if notes else []),
                      machines_of(list(units.values())), "",
                      commits_of(list(units.values())), ""])


def long_verdicts() -> dict[tuple[str, str], str]:
    """Per (CPU family, agent) of the long float64 check: within the bound; beyond it but no
    faster than its control (ours from the same weights nudged by a rounding-sized amount)
    parts from ours; or different."""
    out = {}
    for u in load_units("equivalence_long").values():
        for c in u["cases"]:
            own = c["control_max_by_update"]
            beyond = {m: v for m, v in c["param_max_by_update"].items() if v > u["param_tol"]}
            if c["passed"]:
                verdict = "within the bound"
            elif all(v <= 10 * own.get(m, 0.0) for m, v in beyond.items()):
                verdict = "beyond the bound, as ours parts from itself"
            else:
                verdict = "**parts faster than ours from itself**"
            out[(u["capability"], c["agent"])] = verdict
    return out


def render_equivalence_long() -> str:
    """The long float64 check: per CPU family and agent, the parameters' largest relative
    difference as the updates go on, ours against the authors' and (the control) ours
    against ours nudged; the verdict; the figure ``benchmarks/twin/equivalence_long.png``."""
    twins = list(load_units("equivalence_long").values())
    if not twins:
        return "No unit has finished yet: `python benchmarks/campaign.py` runs them.\n"
    verdicts = long_verdicts()
    first = twins[0]
    sz, n = first["sizes"], first["updates"]
    marks = [str(m) for m in (first["record_every"], n // 4, n // 2, 3 * n // 4, n)]
    lines = [f"float64 on walker states at the state twins' sizes (hidden {sz['hidden_dim']}, "
             f"z_dim {sz['z_dim']}, batch {sz['batch_size']}), {n} updates; the largest "
             "relative parameter difference after N updates, ours − the authors' (both "
             f"from the authors' initial weights, seed {first['init_seed']}) / ours − ours "
             f"from those weights nudged by {first['nudge']:g} (the control); bound "
             f"{first['param_tol']:g}:", "",
             "| CPU family (torch capability) | agent | max loss rel | "
             + " | ".join(f"after {m}" for m in marks) + " | verdict |",
             "|" + " --- |" * (4 + len(marks))]
    for u in twins:
        for c in u["cases"]:
            own = c["control_max_by_update"]
            cells = [f"{c['param_max_by_update'][m]:.1e} / {own[m]:.1e}" for m in marks]
            lines.append(f"| {u['capability']} | {c['agent'].upper()} | {c['loss_max']:.1e} | "
                         + " | ".join(cells) + f" | {verdicts[(u['capability'], c['agent'])]} |")
    path = figure_path("equivalence_long.png", "benchmarks/twin")
    if path is not None:
        _plot_equivalence_long(twins, path)
    figure = ["![the parameters' difference by update, ours − the authors' and ours − ours "
              "nudged](equivalence_long.png)", ""]
    return "\n".join([*lines, "", *figure, machines_of(twins), "", commits_of(twins), ""])


def _plot_equivalence_long(twins: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from srcp_gym.atomic import save_figure

    agents = [c["agent"] for c in twins[0]["cases"]]
    fig, axes = plt.subplots(1, len(agents), figsize=(4.2 * len(agents), 3.3), sharey=True)
    for ax, agent in zip(np.atleast_1d(axes), agents, strict=True):
        for u in twins:
            c = next(c for c in u["cases"] if c["agent"] == agent)
            steps = sorted(c["param_max_by_update"], key=int)
            ax.semilogy([int(m) for m in steps], [c["param_max_by_update"][m] for m in steps],
                        "o-", ms=3, label=f"ours − authors' ({u['capability']})")
            own = c["control_max_by_update"]
            ms = sorted(own, key=int)
            ax.semilogy([int(m) for m in ms], [max(own[m], 1e-17) for m in ms], "s--",
                        ms=3, label=f"ours − ours nudged {u['nudge']:g} ({u['capability']})")
        ax.axhline(twins[0]["param_tol"], color="k", lw=0.8, ls=":", label="bound")
        ax.set_title(agent.upper(), fontsize=9)
        ax.set_xlabel("update", fontsize=8)
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel("largest relative parameter difference", fontsize=8)
    np.atleast_1d(axes)[0].legend(fontsize=7)
    fig.suptitle("float64, walker states at the twins' sizes: how far the two codes part, "
                 "beside how far ours parts from itself", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path, dpi=80)  # closes it


#: What the speed table compares against: the issue's target for our update rate.
SPEED_TARGET = 2.0


def speed_ratios(unit: dict[str, Any]) -> dict[tuple[str, int], list[float]]:
    """{(method, batch): [authors' ms / our ms, per round]}: each round's sides ran one after
    the other, so a slow spell of the machine hits both."""
    ratios: dict[tuple[str, int], list[float]] = {}
    for mine in unit["ours"]:
        theirs = [a for a in unit["authors"] if (a["method"], a["batch"], a["round"])
                  == (mine["method"], mine["batch"], mine["round"])]
        if theirs:
            ratios.setdefault((mine["method"], mine["batch"]), []).append(
                theirs[0]["median_ms"] / mine["ms_median"])
    return ratios


def _per_unit_page(benchmark: str, section: Callable[[dict[str, Any]], list[str]]) -> str:
    """Each of ``benchmark``'s units' section (by unit name, a CPU family), then the machines
    and commits of them all."""
    units = load_units(benchmark)
    if not units:
        return "No unit has finished yet: `python benchmarks/campaign.py` runs them.\n"
    parts = [line for _, unit in sorted(units.items()) for line in (*section(unit), "")]
    return "\n".join([*parts, machines_of(list(units.values())), "",
                      commits_of(list(units.values())), ""])


def render_speed() -> str:
    """Per CPU family and precision: our and the authors' ms per update (medians over the
    rounds) and the authors'/ours ratio (the median of the rounds' ratios, and their
    range), against the 2× target."""
    def section(unit: dict[str, Any]) -> list[str]:
        lines = [f"**{unit['capability']}, ours in {unit['precision']}** (the authors' in "
                 f"fp32; {unit['threads']} thread, {unit['steps']} timed steps after "
                 f"{unit['warmup']} warm-up, {unit['rounds']} rounds):", "",
                 "| method | batch | ours, ms/update | authors', ms/update | authors' / ours "
                 f"(range over rounds) | target ≥ {SPEED_TARGET:g}× |",
                 "| --- | --- | --- | --- | --- | --- |"]
        for (method, batch), ratios in speed_ratios(unit).items():
            ours = np.median([r["ms_median"] for r in unit["ours"]
                              if (r["method"], r["batch"]) == (method, batch)])
            theirs = np.median([r["median_ms"] for r in unit["authors"]
                                if (r["method"], r["batch"]) == (method, batch)])
            ratio = float(np.median(ratios))
            lines.append(f"| {method.upper()} | {batch} | {ours:.0f} | {theirs:.0f} | "
                         f"{ratio:.2f}× ({min(ratios):.2f}–{max(ratios):.2f}) | "
                         f"{'met' if ratio >= SPEED_TARGET else 'not met'} |")
        return lines

    return _per_unit_page("speed", section)


def _flop_share(unit: dict[str, Any], method: str) -> float | None:
    """Our FLOPs per step as a share of the authors' for ``method`` (None: not counted)."""
    ours = [r["gflop_per_step"] for r in unit["ours"] if r["method"] == method]
    theirs = [a.get("gflop_per_step") for a in unit["authors"] if a["method"] == method]
    return ours[0] / theirs[0] if ours and ours[0] and theirs and theirs[0] else None


def render_roofline() -> str:
    """Per CPU family: FLOPs per update on both sides, achieved GFLOP/s and its share of the
    peak measured in the same run, our FLOPs as a share of theirs, and one SRCP update's top
    ops by self time."""
    from train_step import ROOFLINE_HEADER, profile_table, roofline_rows

    def section(unit: dict[str, Any]) -> list[str]:
        peak = unit["ours"][0]["peak_gflops"]
        shares = {m: v for m in dict.fromkeys(r["method"] for r in unit["ours"])
                  if (v := _flop_share(unit, m)) is not None}
        lines = [f"**{unit['capability']}**, batch {unit['batch']}, fp32, {unit['threads']} "
                 f"thread, {unit['steps']} timed steps; this run's peak: "
                 f"{peak['matmul']:.0f} GFLOP/s (2048² matmul), {peak['conv']:.0f} GFLOP/s "
                 "(the encoder's convolutions, batch 256):", "", ROOFLINE_HEADER,
                 *roofline_rows(unit["ours"], unit["authors"], peak), "",
                 "Our FLOPs per update as a share of the authors': "
                 + ", ".join(f"{m.upper()} {100 * v:.0f}%" for m, v in shares.items()) + "."]
        profiled = [r for r in unit["ours"] if r.get("profile")]
        if profiled:
            r = profiled[0]
            lines += ["", f"One {r['method'].upper()} update, batch {r['batch']}: the top ops "
                      "by self time:", "", profile_table(r["profile"])]
        return lines

    return _per_unit_page("roofline", section)


def state_path_ratios(unit: dict[str, Any], method: str, base: str = "hilp") -> list[float]:
    """``method``'s ms per step over ``base``'s, round by round (the rounds alternate)."""
    def ms(m: str) -> dict[int, float]:
        return {r["round"]: r["ms_median"] for r in unit["ours"] if r["method"] == m}

    a, b = ms(method), ms(base)
    return [a[k] / b[k] for k in sorted(set(a) & set(b))]


def render_state_path() -> str:
    """Per CPU family: our ms and FLOPs per step on states at zero_shot_small's sizes, and
    each method's time against HILP's (SRCP's target: within 1.5×)."""
    import campaign

    def section(unit: dict[str, Any]) -> list[str]:
        lines = [f"**{unit['capability']}**, batch {unit['batch']}, fp32, {unit['threads']} "
                 f"thread, {unit['steps']} timed steps, {unit['rounds']} rounds (median):", "",
                 "| method | ms / step | GFLOP / step | time / HILP's (range over rounds) |",
                 "| --- | --- | --- | --- |"]
        for m in dict.fromkeys(r["method"] for r in unit["ours"]):
            rows = [r for r in unit["ours"] if r["method"] == m]
            flops = rows[0].get("gflop_per_step")
            ratios = state_path_ratios(unit, m)
            lines.append(f"| {m.upper()} | {np.median([r['ms_median'] for r in rows]):.0f} | "
                         + (f"{flops:.2f}" if flops is not None else "–")
                         + f" | {np.median(ratios):.2f} ({min(ratios):.2f}–{max(ratios):.2f}) |")
        ratio = float(np.median(state_path_ratios(unit, "srcp")))
        return [*lines, "", f"SRCP's step is {ratio:.2f}× HILP's: the ≤ "
                f"{campaign.STATE_PATH_TARGET:g}× target is "
                f"{'met' if ratio <= campaign.STATE_PATH_TARGET else 'not met'}."]

    return _per_unit_page("state_path", section)


def compile_ratios(rows: list[dict[str, Any]], method: str) -> list[float]:
    """Compiled over eager ms per step for ``method``, round by round."""
    def ms(variant_suffix: bool) -> dict[int, float]:
        return {r["round"]: r["ms_median"] for r in rows if r["method"] == method
                and r["variant"].endswith("+compile") == variant_suffix}

    eager, compiled = ms(False), ms(True)
    return [compiled[k] / eager[k] for k in sorted(set(eager) & set(compiled))]


def render_compile() -> str:
    """Per CPU family: eager and compiled ms per step, their ratio, the compile's time."""
    def section(unit: dict[str, Any]) -> list[str]:
        lines = [f"**{unit['capability']}**, fp32, {unit['threads']} thread, "
                 f"{unit['rounds']} rounds (medians):", "",
                 "| observations | method | batch | eager, ms | compiled, ms | compiled / eager "
                 "(range over rounds) | first compiled step, s |",
                 "| --- | --- | --- | --- | --- | --- | --- |"]
        for obs, rows in unit["ours"].items():
            for method in dict.fromkeys(r["method"] for r in rows):
                mine = [r for r in rows if r["method"] == method]
                compiled = [r for r in mine if r["variant"].endswith("+compile")]
                eager = [r["ms_median"] for r in mine if r not in compiled]
                ratio = compile_ratios(rows, method)
                lines.append(
                    f"| {obs} | {method.upper()} | {mine[0]['batch']} | "
                    f"{np.median(eager):.0f} | "
                    f"{np.median([r['ms_median'] for r in compiled]):.0f} | "
                    f"{np.median(ratio):.2f} ({min(ratio):.2f}–{max(ratio):.2f}) | "
                    f"{np.median([r['first_step_s'] for r in compiled]):.0f} |")
        return lines

    return _per_unit_page("compile", section)


def render_model_size() -> str:
    """The bytes of a full-size model file with and without the optimisers' states."""
    def section(unit: dict[str, Any]) -> list[str]:
        return [f"Full-size networks on {unit['observations']}, after one update "
                "(MiB; the save's seconds on this machine):", "",
                "| method | model file | `include_optimizer=False` | the networks' tensors "
                "(target copies included) | save, s (full / without the optimisers) |",
                "| --- | --- | --- | --- | --- |",
                *(f"| {r['method'].upper()} | {r['file_bytes'] / 2**20:.0f} | "
                  f"{r['inference_file_bytes'] / 2**20:.0f} | "
                  f"{r['network_bytes'] / 2**20:.0f} | {r['file_save_s']:.1f} / "
                  f"{r['inference_file_save_s']:.1f} |" for r in unit["rows"])]

    return _per_unit_page("model_size", section)


def _soak_base(unit: dict[str, Any]) -> float:
    """The resident memory the soak's bound is relative to: its first sample after the
    warm-up."""
    return next(r for step, r in unit["curve"] if step >= unit["warmup"])


def render_soak() -> str:
    """Per CPU family: resident memory from the warm-up's end to the last step against the
    bound, and whether every loss stayed finite; the figure of the memory curve."""
    units = load_units("soak")
    if not units:
        return "No unit has finished yet: `python benchmarks/campaign.py` runs it.\n"
    lines = []
    for capability, u in sorted(units.items()):
        base = _soak_base(u)
        lines.append(f"- **{capability}**: RSS {base:.0f} MiB after the {u['warmup']}-step "
                     f"warm-up, {u['curve'][-1][1]:.0f} MiB at step {u['steps']}; largest "
                     f"growth after it **{100 * u['growth_after_warmup']:+.2f}%** (bound "
                     f"{100 * u['max_growth']:.0f}%); every loss finite: "
                     f"{'yes' if u['losses_finite'] else '**no**'}; "
                     f"{'passes' if u['ok'] else '**fails**'}.")
    path = figure_path("soak.png")
    if path is not None:
        _plot_soak(units, path)
    return "\n".join([*lines, "", "![resident memory over the steps](soak.png)", "",
                      machines_of(list(units.values())), "", commits_of(list(units.values())),
                      ""])


def _plot_soak(units: dict[str, dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from srcp_gym.atomic import save_figure

    fig, ax = plt.subplots(figsize=(6, 3.2))
    for capability, u in sorted(units.items()):
        ax.plot(*zip(*u["curve"]), marker="o", ms=3, label=capability)
        base = _soak_base(u)
        ax.axhline(base * (1 + u["max_growth"]), color="tab:red", ls="--", lw=0.8)
    first = next(iter(units.values()))
    ax.axvline(first["warmup"], color="grey", ls=":", label="end of warm-up")
    ax.set(xlabel="gradient step", ylabel="resident memory (MiB)",
           title=f"SRCP soak, tiny pixels, batch {first['batch_size']}; dashed: the bound")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)  # closes it


def _throughput_row(row: dict[str, Any]) -> str:
    from env_throughput import ratio

    rounds = np.divide(row["ours_fps"], row["raw_fps"])
    return (f"| {row['domain']} | {row['look']} | {np.median(row['raw_fps']):.1f} | "
            f"{np.median(row['ours_fps']):.1f} | {ratio(row):.2f} ({rounds.min():.2f}–"
            f"{rounds.max():.2f}) |")


def render_env_throughput() -> str:
    """Per CPU family: each domain and look's raw and our frames per second (medians over
    the rounds) and ours/raw (the median of each round's ratio, and their range)."""
    def section(unit: dict[str, Any]) -> list[str]:
        rows = unit["rows"]
        return [f"**{unit['capability']}** ({rows[0]['steps']} steps, "
                f"{len(rows[0]['raw_fps'])} rounds alternating raw and ours, "
                f"MUJOCO_GL={unit.get('gl')}):", "",
                "| domain | look | raw fps (median) | ours fps (median) | ours/raw: median of "
                "the rounds' ratios (range) |", "| --- | --- | --- | --- | --- |",
                *map(_throughput_row, rows)]

    return _per_unit_page("env_throughput", section)


def _pixel_twins(units: dict[str, dict[str, Any]]) -> tuple[list[dict[str, Any]],
                                                            dict[int, tuple[float, float, float]]]:
    """The fp32 pixel twins by seed, and by seed with a timing control its (ours with the
    authors' timing, ours, authors') 4-task average."""
    fp32 = sorted((u for u in units.values() if u.get("precision", "fp32") == "fp32"
                   and not u.get("authors_timing")), key=lambda u: u["seed"])
    timed = {u["seed"]: u for u in units.values() if u.get("authors_timing")}
    return fp32, {u["seed"]: (_avg(timed[u["seed"]]["ours"]), _avg(u["ours"]),
                              _avg(u["theirs"])) for u in fp32 if u["seed"] in timed}


def _pixel_bf16(units: dict[str, dict[str, Any]]) -> tuple[dict[int, dict[str, Any]],
                                                            dict[int, dict[str, Any]]]:
    """The bf16 pixel units by seed: those on their fp32 twin's batches, and the others'
    same-batches checks (units from before the check ran on the twin's machine count as
    on its batches)."""
    bf16 = {u["seed"]: u for u in units.values() if u.get("precision") == "bf16"}
    apart = {s: u["same_batches"] for s, u in bf16.items()
             if not u.get("same_batches", {"holds": True})["holds"]}
    return {s: u for s, u in bf16.items() if s not in apart}, apart


def _bf16_diffs(fp32: list[dict[str, Any]], bf16: dict[int, dict[str, Any]]) -> list[float]:
    """bf16 − fp32 of ours (the 4-task average), seed by seed, over the paired seeds."""
    return [_avg(bf16[u["seed"]]["ours"]) - _avg(u["ours"]) for u in fp32 if u["seed"] in bf16]


def bf16_pixels_verdict(fp32: list[dict[str, Any]], bf16: dict[int, dict[str, Any]]) -> str:
    """The twin README's rule for "bf16 holds on pixels", over the fp32 twins of every pixel
    twin seed and the bf16 units paired with them: the paired interval of bf16 − fp32 (the
    4-task average) not below 0, and bf16's mean φ and ψ losses at the last step inside the
    range of the fp32 runs' (ours and the authors', every seed)."""
    import campaign

    from srcp_sb3.statistics import bootstrap_ci

    paired = [u for u in fp32 if u["seed"] in bf16]
    if len(paired) < len(campaign.PIXEL_TWIN_SEEDS):
        return (f"not decided yet ({len(paired)} of {len(campaign.PIXEL_TWIN_SEEDS)} seeds "
                "paired)")
    last = str(paired[0]["steps"])
    diffs = _bf16_diffs(paired, bf16)
    failed = ["bf16 − fp32's interval lies below 0"] if bootstrap_ci(np.asarray(diffs))[1] < 0 \
        else []
    for key, name in (("phi_loss", "φ"), ("sf_loss", "ψ")):
        ref = [u["losses_at"][side][last][key] for u in paired for side in ("ours", "theirs")]
        mean = float(np.mean([bf16[u["seed"]]["losses_at"]["ours_bf16"][last][key]
                              for u in paired]))
        if not min(ref) <= mean <= max(ref):
            failed.append(f"bf16's mean {name} loss {mean:.3g} is outside the fp32 runs' "
                          f"{min(ref):.3g}–{max(ref):.3g}")
    return "does not hold: " + "; ".join(failed) if failed else "holds"


def render_twin_pixels() -> str:
    """Per seed: both SRCPs' zero-shot returns after the same batches, the paired difference,
    ours with the authors' target timing, their φ and ψ losses at the last step; ours in bf16
    beside ours in fp32 where run."""
    units = load_units("twin_pixels")
    fp32, timed = _pixel_twins(units)
    if not fp32:
        return "No unit has finished yet: `python benchmarks/campaign.py` runs them.\n"
    tasks = sorted(fp32[0]["ours"])
    last = str(fp32[0]["steps"])
    lines = ["| seed | ours | authors' | ours − authors' | ours, the authors' timing | "
             "φ ours / authors' | ψ ours / authors' |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for u in fp32:
        o, t = np.mean([u["ours"][k] for k in tasks]), np.mean([u["theirs"][k] for k in tasks])
        lo, lt = u["losses_at"]["ours"][last], u["losses_at"]["theirs"][last]
        timing = f"{timed[u['seed']][0]:.1f}" if u["seed"] in timed else "—"
        lines.append(f"| {u['seed']} | {o:.1f} | {t:.1f} | {o - t:+.1f} | {timing} | "
                     f"{lo['phi_loss']:.3g} / {lt['phi_loss']:.3g} | "
                     f"{lo['sf_loss']:.3g} / {lt['sf_loss']:.3g} |")
    ours = [np.mean([u["ours"][k] for k in tasks]) for u in fp32]
    theirs = [np.mean([u["theirs"][k] for k in tasks]) for u in fp32]
    diff = np.subtract(ours, theirs)
    summary = [f"Over {len(fp32)} seed(s): ours {mean_ci(ours)}, authors' {mean_ci(theirs)}, "
               f"paired difference {mean_ci(diff)}."]
    bf16, apart = _pixel_bf16(units)
    if bf16:
        paired = [u for u in fp32 if u["seed"] in bf16]

        def last_losses(side: str, rows: list[dict[str, Any]]) -> str:
            return " / ".join(f"{np.mean([u['losses_at'][side][last][k] for u in rows]):.3g}"
                              for k in ("phi_loss", "sf_loss"))

        summary.append(f"Ours in bf16 on the same batches ({len(paired)} seed(s)): "
                       f"{mean_ci([_avg(bf16[u['seed']]['ours']) for u in paired])}; bf16 − "
                       f"fp32 {mean_ci(_bf16_diffs(paired, bf16))}; φ / ψ "
                       f"loss at step {last}, mean over those seeds: bf16 "
                       f"{last_losses('ours_bf16', [bf16[u['seed']] for u in paired])}, fp32 "
                       f"{last_losses('ours', paired)}. **bf16 on pixels, by the rule "
                       f"above: {bf16_pixels_verdict(fp32, bf16)}.**")
    if apart:
        summary.append("Not paired, not on the fp32 run's batches (the first update's losses "
                       "differ from its first row; the data were collected again on another "
                       "machine): bf16 seed(s) " + ", ".join(
                           f"{s} ({a['max_rel']:.1e} > {a['tolerance']:g})" if "max_rel" in a
                           else f"{s} ({a['why']})" for s, a in sorted(apart.items())) + ".")
    elif not bf16:
        summary.append("Ours in bf16 on the same batches: not run yet (its units need a CPU "
                       "with native bf16).")
    if timed:
        trios = list(timed.values())
        summary.append(f"Ours with the authors' target timing (`phi_targets_in_loss=True`) on "
                       f"the same batches and draws ({len(trios)} seed(s)): "
                       f"{mean_ci([p for p, _, _ in trios])}; − ours "
                       f"{mean_ci([p - o for p, o, _ in trios])}, − authors' "
                       f"{mean_ci([p - t for p, _, t in trios])}.")
    else:
        summary.append("Ours with the authors' target timing on the same batches: not run "
                       "yet (`twin_pixels/srcp_timing_s*` units).")
    setting = (f"SRCP, walker RND pixels ({fp32[0]['transitions']} transitions), "
               f"{fp32[0]['steps']} steps at batch {fp32[0]['batch_size']}, heads "
               f"{fp32[0]['width']}, fp32; {fp32[0]['eval_episodes']} episodes per task; "
               "average over the 4 tasks:")
    return "\n".join([setting, "", *lines, "", *summary, "",
                      machines_of(list(units.values())), "", commits_of(list(units.values())),
                      ""])


def _random_level(units: dict[str, dict[str, Any]]) -> float | None:
    r = units.get("random")
    return float(np.mean(list(r["returns"].values()))) if r else None


def _older(unit: dict[str, Any]) -> str:
    """The mark of a curve unit evaluated with fewer episodes than the protocol's now."""
    import campaign

    return "" if campaign.curve_current(unit) else "†"


def _episodes_note(runs: list[dict[str, Any]]) -> str:
    import campaign

    older = sorted({u["eval_episodes"] for u in runs if _older(u)})
    return f"{campaign.CURVE_EPISODES} episodes per task" + (
        f" (†: still {', '.join(map(str, older))}, evaluated again from the model kept at "
        "that budget as the queue reaches it)" if older else "")


def render_pixel_curves() -> str:
    """Zero-shot returns on RND walker pixels by budget, against the random-action level;
    the figure ``docs/benchmarks/pixel_curves.png``."""
    units = load_units("pixel_curves")
    runs = [u for k, u in units.items() if k not in ("random", "step_time")]
    lines = []
    if "step_time" in units:
        st = units["step_time"]
        lines += [f"Measured before the curves, {st['threads']} thread, precision "
                  f"`{st['precision']}`: " + ", ".join(
                      f"{m.upper()} {v:.0f} ms per step ({st['hours_for_10k'][m]:.1f} h for "
                      "10,000)" for m, v in st["ms_per_step"].items()) + ".", ""]
        from campaign import CURVE_BUDGETS, CURVE_HOURS, planned_budgets

        cut = {m: planned_budgets(v)[-1] for m, v in st["ms_per_step"].items()
               if planned_budgets(v)[-1] < CURVE_BUDGETS[-1]}
        lines += [f"The plan from it: about {CURVE_HOURS:.0f} h of training per method on "
                  "one core. " + ("; ".join(f"{m.upper()} stops at {b} steps"
                                            for m, b in cut.items())
                                  + f": one core cannot reach {CURVE_BUDGETS[-1]} steps in "
                                  "that time." if cut else
                                  f"Every method reaches {CURVE_BUDGETS[-1]} steps in that "
                                  "time."), ""]
    rand = _random_level(units)
    if rand is not None:
        r = units["random"]
        lines += [f"Random actions, the same evaluation ({r['eval_episodes']} episodes per "
                  f"task): average {rand:.1f} (" + ", ".join(
                      f"{t} {v:.1f}" for t, v in sorted(r["returns"].items())) + ").", ""]
    if not runs:
        return "\n".join(lines + ["No training unit has finished yet.", ""])
    budgets = sorted({u["steps"] for u in runs})
    import campaign

    methods = [m for m in campaign.curve_methods() if any(u["method"] == m for u in runs)]
    table = ["| method | " + " | ".join(f"{b} steps" for b in budgets) + " |",
             "|" + " --- |" * (len(budgets) + 1)]
    for m in methods:
        cells = []
        for b in budgets:
            u = next((u for u in runs if u["method"] == m and u["steps"] == b), None)
            cells.append(f"{np.mean(list(u['returns'].values())):.1f}{_older(u)}"
                         if u else "–")
        table.append(f"| {m.upper()} | " + " | ".join(cells) + " |")
    path = figure_path("pixel_curves.png")
    if path is not None:
        _plot_pixel_curves(runs, methods, units.get("random"), path)
    return "\n".join([*lines, "Average return over the 4 walker tasks, seed 0, "
                      f"{_episodes_note(runs)}, clean:", "", *table, "",
                      "![returns by budget](pixel_curves.png)", "",
                      machines_of(list(units.values())), "",
                      commits_of(list(units.values())), ""])


def render_pixel_table() -> str:
    """(c)'s answer (each method's distance from the random level at each budget, with its
    interval) and (d): the three methods at the first budget where one leaves random, 3 seeds,
    clean and under color_hard, IQM with stratified-bootstrap intervals and P(SRCP > X); or
    the plain statement that no budget did and (d) is skipped."""
    import campaign

    curves = load_units("pixel_curves")
    if "random" not in curves:
        return ("(c)'s answer and (d) wait for the random level and the curves "
                "(`pixel_curves/*` units).\n")
    random = curves["random"]["episodes"]
    runs = {k: u for k, u in curves.items() if k not in ("random", "step_time")}
    if not runs:
        return "(c)'s answer waits for the curves' first budget.\n"
    budgets = sorted({u["steps"] for u in runs.values()})
    lines = ["Each method's 4-task average minus the random level's, with its 95% interval "
             f"(bootstrap over each task's episodes, both sides; "
             f"{_episodes_note(list(runs.values()))}); **bold**: clearly above "
             f"random (the interval above 0 and a gain of at least "
             f"{campaign.CLEAR_GAIN:.0%} of the random level); _italic_: clearly below it, "
             "by the same rule:", "",
             "| method | " + " | ".join(f"{b} steps" for b in budgets) + " |",
             "|" + " --- |" * (len(budgets) + 1)]
    halves = []  # each interval's half-width: how small a gain this evaluation can see
    for m in campaign.curve_methods():
        cells = []
        for b in budgets:
            u = runs.get(f"{m}_s0_{b}")
            if u is None:
                cells.append("–")
                continue
            d, lo, hi = campaign.above_random(u["episodes"], random)
            halves.append((hi - lo) / 2)
            cell = f"{d:+.1f} [{lo:+.1f}, {hi:+.1f}]"
            if campaign.clearly_above(u["episodes"], random):
                cell = f"**{cell}**"
            elif campaign.clearly_above(u["episodes"], random, below=True):
                cell = f"_{cell}_"
            cells.append(cell + _older(u))
        lines.append(f"| {m.upper()} | " + " | ".join(cells) + " |")
    lines += ["", _curve_order(runs, budgets, campaign.CURVE_METHODS), ""]
    budget = campaign.table_budget()
    if budget is None and not campaign.curves_complete():
        return "\n".join([*lines, "(d) waits for its budget: the first at which a method is "
                           "clearly above random, once every method's units up to it have "
                           "landed.", ""])
    if budget is None:
        return "\n".join([*lines, f"**No method is clearly above random at any budget up to "
                           f"{budgets[-1]} steps, so (d) is skipped: that is the finding.** "
                           "What it means is bounded by the evaluation: with one seed and "
                           f"{campaign.CURVE_EPISODES} episodes per task, "
                           f"the intervals' half-width is {np.median(halves):.1f} points "
                           f"(median; {min(halves):.1f}–{max(halves):.1f}), so a gain over "
                           "random smaller than that could not be seen here. Within that "
                           "resolution, these pixel budgets on one core are too small for "
                           "SRCP, HILP or FB to leave the random-action level.", ""])
    lines.append(f"The first budget at which a method is clearly above random: **{budget} "
                 f"steps**. (d) runs SRCP, HILP and FB there with {len(campaign.TABLE_SEEDS)} "
                 "seeds (seed 0 is the curve's run), clean and under DMC-GB's `color_hard`.")
    table = [u for u in load_units("pixel_table").values() if u["steps"] == budget]
    apart = sorted(u["method"].upper() for u in table if u["seed"] == 0
                   and not u.get("from_curve_run", True))
    if apart:  # the curve's model was not on the machine that ran the unit
        lines[-1] += (f" Seed 0 of {', '.join(apart)}: its own run with the curve's seed and "
                      "settings, the curve's model not being on the machine that ran it.")
    lines.append("")
    if not table:
        return "\n".join([*lines, "No (d) unit has finished yet (`pixel_table/*`).", ""])
    import srcp_gym
    from srcp_sb3.statistics import aggregate_table, plot_aggregates

    top = float(srcp_gym.DOMAINS["walker"].steps_per_episode())
    every: dict[str, np.ndarray] = {}  # the figure's rows: method · evaluation
    for evaluation in campaign.TABLE_EVALUATIONS:
        scores = {}
        for m in campaign.CURVE_METHODS:
            us = sorted((u for u in table if u["method"] == m), key=lambda u: u["seed"])
            if us:
                tasks = sorted(us[0]["returns"][evaluation])
                scores[m] = np.array([[u["returns"][evaluation][t] / top for t in tasks]
                                      for u in us])
        seeds = ", ".join(f"{m.upper()} {len(v)} seed{'s' * (len(v) != 1)}"
                          for m, v in scores.items())
        lines += [f"**{evaluation}** ({seeds}; return ÷ {top:.0f}, over seeds × tasks; "
                  "P(srcp > method): rliable's probability of improvement):", "",
                  aggregate_table(scores, "srcp" if "srcp" in scores else None).rstrip(), ""]
        every.update({f"{m} · {evaluation}": v for m, v in scores.items()})
    path = figure_path("pixel_table.png")
    if path is not None:
        rand = _random_level(curves) / top
        plot_aggregates(every, path, note=f"RND walker pixels, {budget} steps (seeds × tasks, "
                        f"return ÷ {top:.0f}); random actions: {rand:.3f} (mean)")
    return "\n".join([*lines, "![(d): the aggregates with their intervals](pixel_table.png)",
                       "", machines_of(table), "", commits_of(table), ""])


def _curve_order(runs: dict[str, dict[str, Any]], budgets: list[int],
                 methods: tuple[str, ...]) -> str:
    """The methods ranked by their 4-task average at each budget where all of them have run,
    beside the paper's order (``methods`` as given: SRCP > HILP > FB). One seed: a ranking,
    not a test."""
    said = []
    for b in budgets:
        units = [runs.get(f"{m}_s0_{b}") for m in methods]
        if any(u is None for u in units):
            continue
        avg = {m: _avg(u["returns"]) for m, u in zip(methods, units, strict=True)}
        ranked = sorted(methods, key=lambda m: -avg[m])
        said.append(f"{b} steps: {' > '.join(m.upper() for m in ranked)}"
                    + (" (the paper's order)" if tuple(ranked) == methods else ""))
    paper = " > ".join(m.upper() for m in methods)
    return (f"Ranked by the average (seed 0 only; the paper's order is {paper}): "
            + ("; ".join(said) if said else "no budget has all three yet") + ".")


def _average_and_half_width(episodes: dict[str, list[float]]) -> tuple[float, float]:
    """The 4-task average of per-task means and its normal 95% half-width (the tasks'
    episodes independent)."""
    tasks = sorted(episodes)
    mean = float(np.mean([np.mean(episodes[t]) for t in tasks]))
    var = sum(np.var(episodes[t], ddof=1) / len(episodes[t]) for t in tasks) / len(tasks) ** 2
    return mean, 1.96 * float(np.sqrt(var))


def _plot_pixel_curves(runs: list[dict[str, Any]], methods: list[str],
                       random: dict[str, Any] | None, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from campaign import CURVE_BUDGETS

    from srcp_gym.atomic import save_figure

    fig, ax = plt.subplots(figsize=(7.2, 3.6))
    for i, m in enumerate(methods):
        pts = sorted((u["steps"], *_average_and_half_width(u["episodes"]))
                     for u in runs if u["method"] == m)
        steps, means, half = zip(*pts)
        # Methods side by side at each budget, so their intervals do not hide each other.
        offset = (i - (len(methods) - 1) / 2) * 120
        ax.errorbar([s + offset for s in steps], means, yerr=half, marker="o", capsize=3,
                    label=m.upper())
    if random is not None:
        level, half = _average_and_half_width(random["episodes"])
        ax.axhline(level, color="grey", ls="--", label="random actions")
        ax.axhspan(level - half, level + half, color="grey", alpha=0.15)
    ax.set_xlim(0, CURVE_BUDGETS[-1] + 500)
    ax.set_xticks([0, *CURVE_BUDGETS])
    ax.set_xlabel("gradient steps (batch 64)")
    ax.set_ylabel("average return, 4 walker tasks")
    ax.set_title("RND walker pixels, seed 0: zero-shot return by budget\n"
                 "(bars and band: 95% intervals over the evaluation episodes)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    save_figure(fig, path)  # closes it


def render_stability_diagnosis() -> str:
    """SRCP against w/o SE: when each diagnostic starts to grow, and the figures."""
    units = load_units("stability")
    diag = {k: u for k, u in units.items() if k.startswith("diagnose_")}
    if not diag:
        return "No unit has finished yet: `python benchmarks/campaign.py` runs them.\n"
    import stability

    out = []
    for obs in ("states", "pixels"):
        runs = {u["method"]: u for u in diag.values() if u["obs_type"] == obs}
        if not runs:
            continue
        name = f"stability_{obs}.png"
        path = figure_path(name)
        if path is not None:
            stability.plot_diagnosis(obs, runs, path)
        arms = ", ".join(stability.arm_order(runs))
        out += [f"**{obs}** ({arms}; {next(iter(runs.values()))['steps']} steps): when each "
                "quantity leaves its level at step 100 for good (↑ N: "
                "from step N it stays above twice that level; ↓ N: below half of it; – : "
                "never), and its value at the first diagnostic (step 10) and at the end:",
                "", *stability.onset_table(runs), "",
                f"![diagnostics on {obs}]({name})", ""]
    return "\n".join([*out, machines_of(list(diag.values())), "",
                      commits_of(list(diag.values())), ""])


SCALES_HEADER = ("| variant | final φ loss | final \\|V\\| | √(φ loss) / \\|V\\| | final ψ loss "
                 "| final \\|Q\\| | √(ψ loss) / \\|Q\\| |")


def render_stability_screen() -> str:
    """The variants' zero-shot returns (walker states), mean over seeds with 95% CIs."""
    units = load_units("stability")
    screen = [u for k, u in units.items() if k.startswith("screen_")]
    if not screen:
        return "No unit has finished yet: `python benchmarks/campaign.py` runs them.\n"
    lines = ["| variant | setting | seeds | average (95% CI) | − SRCP, paired by seed (95% CI) |",
             "| --- | --- | --- | --- | --- |"]
    scales = [SCALES_HEADER, "|" + " --- |" * 7]
    import stability

    from srcp_sb3.statistics import bootstrap_ci

    order = list(stability.VARIANTS)  # the default first, then the variants as listed
    base = {u["seed"]: _avg(u["returns"]) for u in screen if u["variant"] == "srcp"}
    verdicts: dict[str, list[str]] = {}
    for variant in sorted(dict.fromkeys(u["variant"] for u in screen),
                          key=lambda v: order.index(v) if v in order else len(order)):
        us = sorted((u for u in screen if u["variant"] == variant), key=lambda u: u["seed"])
        avg = [_avg(u["returns"]) for u in us]
        diff = [_avg(u["returns"]) - base[u["seed"]] for u in us if u["seed"] in base]
        setting = ", ".join(f"`{k}={v}`" for k, v in us[0]["settings"].items()) or "the default"
        paired = "–" if variant == "srcp" or not diff else mean_ci(diff)
        lines.append(f"| {variant} | {setting} | {len(us)} | {mean_ci(avg)} | {paired} |")
        scales.append(f"| {variant} | " + " | ".join(_final_scales(us)) + " |")
        if variant != "srcp" and len(diff) >= MIN_CI:
            lo, hi = bootstrap_ci(np.asarray(diff))
            where = "above 0" if lo > 0 else "below 0" if hi < 0 else "includes 0"
            verdicts.setdefault(where, []).append(f"`{variant}`")
    reading = []
    if verdicts:
        reading = ["Against SRCP on the same seeds, the paired difference's 95% CI "
                   + "; ".join(f"{w} for {', '.join(v)}" for w, v in verdicts.items()) + ".",
                   ""]
    arms = stability.confirm_arms()
    if arms is not None:
        beat = stability.beat_srcp(stability.screen_summary() or {})
        chosen = ", ".join(f"`{a}`" for a in arms if a in stability.VARIANTS and a != "srcp")
        reading += [(f"{', '.join(f'`{v}`' for v in beat)} beat SRCP's mean; the "
                     f"confirmation takes {chosen} (below)." if beat else
                     f"No variant's mean beats SRCP's; the confirmation takes {chosen}, the "
                     "best-returning of those that end with lower φ and ψ losses than SRCP "
                     "(below)." if arms else
                     "No variant beats SRCP or holds its φ and ψ losses down: nothing is "
                     "confirmed, and this table is the finding."), ""]
    figure = []
    if any("loss_curve" in u for u in screen):
        path = figure_path("stability_screen.png")
        if path is not None:
            stability.plot_screen(screen, path)
        figure = ["![the variants' φ and ψ losses](stability_screen.png)", ""]
    return "\n".join([f"Walker states, {screen[0]['steps']} steps, zero_shot_small.py's "
                      "protocol:", "", *lines, "", *reading,
                      "Each TD loss beside the scale of what it fits (HILP's mean value V, "
                      "the actor's mean Q = ψ·z), the mean of the last 5 logged rows over the "
                      "seeds; a variant's seeds without the scales logged show –:", "",
                      *scales, "", *figure, machines_of(screen), "",
                      commits_of(screen), ""])


def _final_scales(units: list[dict[str, Any]]) -> list[str]:
    """φ's loss, |V|, √(φ loss)/|V|, ψ's loss, |Q|, √(ψ loss)/|Q|: means over ``units``
    (each ratio per unit first), "–" where no unit has it."""
    def mean(values: list[float]) -> str:
        v = np.asarray(values, float)
        v = v[np.isfinite(v)]
        return f"{v.mean():.3g}" if v.size else "–"

    cells = []
    for loss, scale in (("phi_loss", "phi_value"), ("sf_loss", "q")):
        la = [u.get("final_losses", {}).get(loss, np.nan) for u in units]
        sc = [abs(u.get("final_scales", {}).get(scale, np.nan)) for u in units]
        cells += [mean(la), mean(sc), mean([np.sqrt(a) / b if b else np.nan
                                            for a, b in zip(la, sc, strict=True)])]
    return cells


def _confirmation() -> tuple[dict[int, list[dict[str, Any]]], list[dict[str, Any]]]:
    """The stability confirmation's units by budget (seed order), and the random-action
    units of the same protocol."""
    units = load_units("stability")
    confirm = sorted((u for k, u in units.items() if k.startswith("confirm_")),
                     key=lambda u: u["seed"])
    randoms = sorted((u for k, u in units.items() if k.startswith("random_")),
                     key=lambda u: u["seed"])
    return ({b: [u for u in confirm if u["steps"] == b]
             for b in sorted({u["steps"] for u in confirm})}, randoms)


def _scores(at: list[dict[str, Any]], arms: list[str], randoms: list[dict[str, Any]],
            tasks: list[str]) -> dict[str, np.ndarray]:
    """(seeds, tasks) returns per arm, then random actions' (when it has landed)."""
    scores = {a: np.array([[u["returns"][t] for t in tasks] for u in at if u["arm"] == a])
              for a in arms}
    if randoms:
        scores["random actions"] = np.array([[u["returns"][t] for t in tasks]
                                             for u in randoms])
    return scores


def render_stability_confirm() -> str:
    """The confirmation: per budget, each arm's mean over seeds with its CI, its final φ and
    ψ losses, and P(best variant > arm) (the first arm is the screen's best variant)."""
    from srcp_sb3.statistics import compare

    by_budget, randoms = _confirmation()
    if not by_budget:
        return ("No confirmation unit has finished yet: they are queued once the screen is "
                "complete (`python benchmarks/campaign.py --list`).\n")
    parts = []
    for steps, at in by_budget.items():
        arms = list(dict.fromkeys(u["arm"] for u in at))
        tasks = sorted(at[0]["returns"])
        losses = [SCALES_HEADER.replace("variant", "arm"), "|" + " --- |" * 7]
        losses += [f"| {a} | " + " | ".join(_final_scales([u for u in at if u["arm"] == a]))
                   + " |" for a in arms]
        variant = next((a for a in arms if a not in TWIN_METHODS), arms[0])
        parts += [f"**{steps} steps**:", "",
                  compare(_scores(at, arms, randoms, tasks), variant).rstrip(), "",
                  *losses, ""]
    import stability

    verdict = stability.confirmation_verdict()
    if verdict is None:
        parts += [f"The verdict waits for every seed at {stability.CONFIRM_BUDGETS[-1]} steps.",
                  ""]
    else:
        for v, r in verdict["variants"].items():
            parts.append(f"At {verdict['budget']} steps, {v} − SRCP paired by seed: "
                         f"{r['diff']:+.1f} [{r['lo']:+.1f}, {r['hi']:+.1f}]; final φ and ψ "
                         f"losses {'both' if r['bounded'] else 'not both'} below SRCP's.")
        supported = verdict["supported"]
        parts += ["", f"**Verdict: `{supported}` keeps φ and ψ below SRCP's and raises its "
                  "returns with an interval above 0; it joins the pixel curves as a fourth "
                  "arm.**" if supported else "**Verdict: no variant helped** (none raises "
                  "SRCP's returns with an interval above 0 while keeping φ and ψ below "
                  "SRCP's).", ""]
    everything = [u for at in by_budget.values() for u in at] + randoms
    return "\n".join(["Walker states, zero_shot_small.py's protocol; the variant(s) chosen by "
                      "the screen against SRCP, HILP and FB, trained in the same runs, and "
                      "uniform random actions:", "",
                      *parts, machines_of(everything), "", commits_of(everything), ""])


def _train_seconds(unit: dict[str, Any], units: dict[str, dict[str, Any]]) -> float:
    """A confirmation run's training seconds up to its budget: the screen run it started
    from, or the smaller budget's unit it continued, plus its own."""
    import stability

    seconds = unit.get("train_seconds_this_unit", 0.0)
    if unit.get("started_from_screen_run"):
        return seconds + units[f"screen_{unit['arm']}_s{unit['seed']}"]["train_seconds"]
    smaller = [b for b in stability.CONFIRM_BUDGETS if b < unit["steps"]]
    before = units.get(f"confirm_{unit['arm']}_s{unit['seed']}_{smaller[-1]}") \
        if smaller else None
    return seconds + (_train_seconds(before, units) if before else 0.0)


def _plot_zero_shot_small(cells: dict[tuple[Any, str], list[dict[str, Any]]],
                          path: Path) -> None:
    """Each seed's 4-task average (dots) and their mean (bar) per method and budget; random
    actions as a band (its seeds' range) across the plot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from srcp_gym.atomic import save_figure

    fig, ax = plt.subplots(figsize=(6.4, 3.4))
    colors = {"srcp": "tab:blue", "hilp": "tab:orange", "fb": "tab:green"}
    trained = [(b, m) for b, m in cells if b]
    for i, (b, m) in enumerate(trained):
        avgs = [_avg(u["returns"]) for u in cells[(b, m)]]
        ax.bar(i, np.mean(avgs), color=colors.get(m, "grey"), alpha=0.45)
        ax.scatter(i + np.linspace(-0.15, 0.15, len(avgs)), avgs,  # seeds side by side
                   color=colors.get(m, "grey"), s=14, zorder=3)
    rand = [_avg(u["returns"]) for u in cells.get(("", "random actions"), [])]
    if rand:
        ax.axhspan(min(rand), max(rand), color="grey", alpha=0.25,
                   label=f"random actions ({len(rand)} seeds' range)")
        ax.legend(fontsize=8, loc="upper left")
    ax.set_xticks(range(len(trained)), [f"{m.upper()}\n{b // 1000}k" for b, m in trained])
    ax.set_ylabel("average return, 4 walker tasks")
    ax.set_title("Walker states, zero-shot: each seed (dots) and the mean (bars)", fontsize=10)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    save_figure(fig, path)  # closes it


def render_zero_shot_small() -> str:
    """SRCP, HILP and FB with zero_shot_small.py's protocol (the stability confirmation's
    baseline arms): per task mean ± std over seeds per budget, random actions beside them,
    each method's average with its CI and P(SRCP > it)."""
    from srcp_sb3.statistics import compare

    by_budget, randoms = _confirmation()
    units = load_units("stability")
    columns = [(b, m) for b, at in by_budget.items() for m in TWIN_METHODS
               if any(u["arm"] == m for u in at)]
    if not columns:
        return ("No run has finished yet: they are the stability confirmation's units "
                "(`python benchmarks/campaign.py --list`).\n")
    tasks = _walker_tasks(by_budget[columns[0][0]][0]["returns"])
    cells: dict[tuple[Any, str], list[dict[str, Any]]] = {
        (b, m): [u for u in by_budget[b] if u["arm"] == m] for b, m in columns}
    if randoms:
        cells[("", "random actions")] = randoms

    def spread(values: list[float]) -> str:
        return f"{np.mean(values):.1f}" + (f" ± {np.std(values):.1f}" if len(values) > 1
                                           else "")

    header = [f"{m.upper()} {b // 1000}k" if b else m for b, m in cells]
    lines = ["| task | " + " | ".join(header) + " |", "|" + " --- |" * (len(cells) + 1)]
    for t in tasks:
        lines.append(f"| {t} | " + " | ".join(spread([u["returns"][t] for u in c])
                                             for c in cells.values()) + " |")
    lines.append("| **average** | " + " | ".join(
        f"**{np.mean([_avg(u['returns']) for u in c]):.1f}**" for c in cells.values()) + " |")
    lines.append("| seeds | " + " | ".join(str(len(c)) for c in cells.values()) + " |")
    lines.append("| training s/run | " + " | ".join(
        f"{np.mean([_train_seconds(u, units) for u in c]):.0f}" if b else "–"
        for (b, _), c in cells.items()) + " |")
    compared = []
    for b in sorted({b for b, _ in columns}):
        arms = [m for bb, m in columns if bb == b]
        compared += [f"**{b} steps**:", "",
                     compare(_scores(by_budget[b], arms, randoms, tasks), "srcp").rstrip(), ""]
    everything = [u for c in cells.values() for u in c]
    path = figure_path("zero_shot_small_campaign.png")
    if path is not None:
        _plot_zero_shot_small(cells, path)
    return "\n".join([
        "Mean ± std over seeds (walker states, batch 256, one thread per run; training "
        "seconds on one core beside other work):", "", *lines, "",
        "![each seed's 4-task average by method and budget, against random actions]"
        "(zero_shot_small_campaign.png)", "",
        "Average over tasks with its 95% bootstrap interval over seeds, and P(SRCP > X), "
        "rliable's probability of improvement over tasks and pairs of seeds:", "",
        *compared, machines_of(everything), "", commits_of(everything), ""])


def render_methods() -> str:
    """Every preset of the paper's tables at one budget, best average first: per task mean ±
    std over seeds, the average with its CI, P(SRCP > it) and the training seconds. SRCP,
    HILP and FB are the stability confirmation's runs of the same seeds, random actions its
    random-action units."""
    import campaign

    from srcp_sb3.srcp.presets import PAPER_NAMES
    from srcp_sb3.statistics import bootstrap_ci, probability_of_improvement

    seeds, steps = campaign.PRESET_SEEDS, campaign.PRESET_STEPS
    stab = load_units("stability")
    runs: dict[str, list[dict[str, Any]]] = {
        m: [stab[k] for s in seeds if (k := f"confirm_{m}_s{s}_{steps}") in stab]
        for m in TWIN_METHODS}
    presets = load_units("methods")
    for m in campaign.TABLE_PRESETS:
        runs[m] = [presets[k] for s in seeds if (k := f"{m}_s{s}") in presets]
    runs["random actions"] = [stab[k] for s in seeds if (k := f"random_s{s}") in stab]
    pending = [m for m, done in runs.items() if not done]
    runs = {m: done for m, done in runs.items() if done}
    if "srcp" not in runs or len(runs) == 1:
        return "Nothing to compare yet: `python benchmarks/campaign.py --list` shows the units.\n"
    tasks = _walker_tasks(runs["srcp"][0]["returns"])
    scores = {m: np.array([[u["returns"][t] for t in tasks] for u in done])
              for m, done in runs.items()}
    lines = ["| method | paper | " + " | ".join(tasks) + " | average (95% CI over seeds) | "
             "P(SRCP > it) | seeds | s/run |", "|" + " --- |" * (len(tasks) + 6)]
    for m in sorted(runs, key=lambda m: -scores[m].mean()):
        avg = scores[m].mean(axis=1)
        lo, hi = bootstrap_ci(avg) if len(avg) >= MIN_CI else (np.nan, np.nan)
        ci = f" ({lo:.1f}–{hi:.1f})" if np.isfinite(lo) else ""
        p = "–" if m == "srcp" else f"{probability_of_improvement(scores['srcp'], scores[m]):.2f}"
        seconds = [_train_seconds(u, stab) if m in TWIN_METHODS else u.get("train_seconds")
                   for u in runs[m]]
        cells = [f"{scores[m][:, i].mean():.1f} ± {scores[m][:, i].std():.1f}"
                 for i in range(len(tasks))]
        lines.append(f"| {'`' + m + '`' if m in PAPER_NAMES else m} | "
                     f"{PAPER_NAMES.get(m, '–')} | " + " | ".join(cells)
                     + f" | {avg.mean():.1f}{ci} | {p} | {len(avg)} | "
                     + (f"{np.mean(seconds):.0f}" if None not in seconds else "–") + " |")
    everything = [u for done in runs.values() for u in done]
    return "\n".join([
        f"Walker states, {steps} steps, seeds {', '.join(map(str, seeds))}; mean ± std over "
        "seeds; training seconds on one core beside other work:", "", *lines, "",
        *([f"Queued, no seed landed yet: {', '.join(f'`{m}`' for m in pending)}.", ""]
          if pending else []),
        machines_of(everything), "", commits_of(everything), ""])


def render_exploration() -> str:
    """Each exploration agent's coverage per domain (with its figure, drawn from the stored
    visit counts), and SRCP and HILP zero-shot on RND against random-skill data: per task
    mean ± std over seeds, "–" where the task's reward never appears in the data, and the
    paired difference RND − random-skill by seed."""
    import exploration

    import srcp_gym
    from srcp_gym.datasets.coverage import plot_coverage

    units = load_units("exploration")
    cover = {(u["domain"], u["agent"]): u for u in units.values() if "share" in u}
    if not units:
        return "Nothing landed yet: `python benchmarks/campaign.py --list` shows the units.\n"
    lines = [f"Coverage: {exploration.STEPS} env steps per dataset (states), the share of a "
             f"{exploration.BINS}×{exploration.BINS} grid visited; in brackets the seconds "
             "the collection took on one core, over every attempt ('…': not landed yet):", "",
             "| agent | " + " | ".join(exploration.DOMAINS) + " |",
             "|" + " --- |" * (len(exploration.DOMAINS) + 1)]
    for agent in exploration.COVERAGE_AGENTS:
        # The unit's running time over every attempt: a resumed collection's own timer
        # counts only its last attempt.
        cells = [f"{u['share']:.1%} ({u.get('unit_seconds', u['collect_seconds']):.0f} s)"
                 if (u := cover.get((d, agent))) else "…" for d in exploration.DOMAINS]
        lines.append(f"| {agent} | " + " | ".join(cells) + " |")
    lines.append("")
    for domain in exploration.DOMAINS:
        grids = {a: exploration.decode_grid(u["visits"]) for a in exploration.COVERAGE_AGENTS
                 if (u := cover.get((domain, a)))}
        if grids and (path := figure_path(f"exploration_coverage_{domain}.png")):
            plot_coverage(grids, domain, path)
        if grids:
            lines += [f"![{domain} coverage](exploration_coverage_{domain}.png)", ""]
    runs = [u for u in units.values() if "returns" in u]
    if runs:
        first = runs[0]
        lines += [f"Downstream: SRCP and HILP with zero_shot_small.py's protocol "
                  f"({first['steps']} steps at batch {first['batch_size']}, "
                  f"{first['eval_episodes']} episodes per task, z from "
                  f"{first['inference_transitions']} labelled transitions); mean ± std over "
                  "seeds; '–': the task's reward never appears in the data, so no skill can "
                  "be inferred.", ""]
    for domain in exploration.DOMAINS:
        here = [u for u in runs if u["domain"] == domain]
        if not here:
            continue
        tasks = list(srcp_gym.DOMAINS[domain].tasks)
        lines += [f"**{domain}**", "", "| data | method | " + " | ".join(tasks)
                  + " | average | seeds | s/run |", "|" + " --- |" * (len(tasks) + 5)]
        averages: dict[tuple[str, str], dict[int, float]] = {}
        for data in exploration.DOWNSTREAM_DATA:
            for method in exploration.DOWNSTREAM_METHODS:
                cell = [u for u in here if (u["data"], u["method"]) == (data, method)]
                if not cell:
                    continue
                per = {t: [u["returns"][t] for u in cell if t in u["returns"]] for t in tasks}
                full = [u for u in cell if set(tasks) <= set(u["returns"])]
                averages[(data, method)] = {u["seed"]: _avg(u["returns"]) for u in full}
                avg = (f"{np.mean(list(averages[(data, method)].values())):.1f}"
                       if len(full) == len(cell) else "–")
                lines.append(f"| {data} | {method.upper()} | " + " | ".join(
                    f"{np.mean(v):.1f} ± {np.std(v):.1f}" if v else "–" for v in per.values())
                    + f" | {avg} | {len(cell)} | "
                    f"{np.mean([u['train_seconds'] for u in cell]):.0f} |")
        lines.append("")
        for method in exploration.DOWNSTREAM_METHODS:
            a, b = (averages.get((d, method), {}) for d in exploration.DOWNSTREAM_DATA)
            paired = [a[s] - b[s] for s in sorted(set(a) & set(b))]
            if paired:
                lines += [f"{method.upper()} on {domain}, "
                          f"{exploration.DOWNSTREAM_DATA[0]} − "
                          f"{exploration.DOWNSTREAM_DATA[1]} data, paired by seed: "
                          f"{mean_ci(paired)} (n = {len(paired)}).", ""]
    everything = list(units.values())
    return "\n".join([*lines, machines_of(everything), "", commits_of(everything), ""])


def bf16_gate_pairs() -> dict[str, dict[int, tuple[float, float]]]:
    """Per method, seed → (fp32 average, bf16 average), both from the gate's unit (one
    machine, data and seed)."""
    pairs: dict[str, dict[int, tuple[float, float]]] = {}
    for u in load_units("bf16_gate").values():
        got = u["precisions"]
        pairs.setdefault(u["method"], {})[u["seed"]] = (_avg(got["fp32"]["returns"]),
                                                       _avg(got["bf16"]["returns"]))
    return pairs


def bf16_verdict(diffs: list[float]) -> str:
    """"bf16 lower" when the paired interval of bf16 − fp32 lies below 0."""
    from srcp_sb3.statistics import bootstrap_ci

    if len(diffs) < MIN_CI:
        return f"n < {MIN_CI}: no interval yet"
    return "bf16 lower" if bootstrap_ci(np.asarray(diffs))[1] < 0 else "no loss found"


def render_bf16_gate() -> str:
    """bf16 against fp32 on walker states with the confirmation's protocol, paired by seed."""
    import campaign

    units = load_units("bf16_gate")
    if not units:
        return ("No unit has finished yet: they run on a CPU with native bf16 (AVX512-BF16 or "
                "AMX); `python benchmarks/campaign.py --list` shows them.\n")
    pairs = bf16_gate_pairs()
    lines = [f"Walker states, {campaign.GATE_STEPS} steps, zero_shot_small.py's protocol; "
             "each seed trained in fp32 and in bf16 in the same unit (one machine, data and "
             "initial weights); averages over the four tasks, 95% bootstrap CIs over seeds; "
             "the time ratio is bf16's training seconds over fp32's (median over seeds):", "",
             "| method | fp32 | bf16 | bf16 − fp32, paired | seeds | verdict | bf16 / fp32 "
             "time |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for method in campaign.GATE_METHODS:
        if not (got := pairs.get(method)):
            continue
        fp32, bf16 = zip(*got.values())
        diffs = list(np.subtract(bf16, fp32))
        ratio = np.median([u["precisions"]["bf16"]["train_seconds"]
                           / u["precisions"]["fp32"]["train_seconds"]
                           for u in units.values() if u["method"] == method])
        lines.append(f"| {method.upper()} | {mean_ci(fp32)} | {mean_ci(bf16)} | "
                     f"{mean_ci(diffs)} | {len(diffs)} | {bf16_verdict(diffs)} | "
                     f"{ratio:.2f}× |")
    everything = list(units.values())
    return "\n".join([*lines, "", machines_of(everything), "", commits_of(everything), ""])


def render_readme_summary() -> str:
    """The README's rows for the campaign's results so far, each with its n and page."""
    import campaign

    rows = ["| what is measured | so far | page |", "| --- | --- | --- |"]
    eq = load_units("equivalence")
    if eq:
        worst = {kernel_family(u): max(max(c["loss_max"], c["param_max"]) for c in u["cases"])
                 for u in eq.values()}
        passed = all(c["passed"] for u in eq.values() for c in u["cases"])
        families = sum("kernels" not in u for u in eq.values())
        rows.append("| float64 step equivalence with the authors' agents (6 cases, 3 updates) | "
                    + ("all pass" if passed else "**some fail**") + "; largest relative "
                    "difference " + ", ".join(f"{v:.1e} on {k}" for k, v in worst.items())
                    + f" (n = {families} CPU famil{'y' if families == 1 else 'ies'}) | "
                    "[twins](docs/benchmarks/twin.md) |")
    long = load_units("equivalence_long")
    if long:
        by_family: dict[str, dict[str, list[str]]] = {}
        for (family, agent), verdict in long_verdicts().items():
            by_family.setdefault(family, {}).setdefault(verdict, []).append(agent.upper())

        def said(verdicts: dict[str, list[str]]) -> str:
            return "; ".join(f"{', '.join(dict.fromkeys(a))}: {v}" for v, a in verdicts.items())

        first = next(iter(long.values()))
        rows.append(f"| the same, {first['updates']} updates on states at the twins' sizes | "
                    + " — ".join(f"{f}: {said(v)}" for f, v in sorted(by_family.items()))
                    + f" (n = {len(long)} CPU famil{'y' if len(long) == 1 else 'ies'}) | "
                    "[twins](docs/benchmarks/twin.md) |")
    throughput = load_units("env_throughput")
    if throughput:
        from env_throughput import ratio

        ratios = [ratio(r) for u in throughput.values() for r in u["rows"]]
        rows.append(f"| our pixel envs' frames per second against raw dm_control (walker, "
                    f"cheetah, quadruped; both looks) | {min(ratios):.2f}–{max(ratios):.2f}× "
                    f"(n = {len(throughput)} CPU famil{'y' if len(throughput) == 1 else 'ies'}) "
                    "| [environment throughput](docs/benchmarks/env-throughput.md) |")
    for _, unit in sorted(load_units("speed").items()):
        cells = [f"{m.upper()} {b}: {np.median(r):.2f}×"
                 for (m, b), r in speed_ratios(unit).items()]
        rows.append(f"| our update rate against the authors' on pixels ({unit['capability']}, "
                    f"ours in {unit['precision']}, theirs in fp32, one thread; target "
                    f"≥ {SPEED_TARGET:g}×) | " + ", ".join(cells)
                    + f" (n = {unit['rounds']} rounds) | [training speed]"
                    "(docs/benchmarks/speed.md) |")
    for capability, u in sorted(load_units("roofline").items()):
        shares = {m: v for m in dict.fromkeys(r["method"] for r in u["ours"])
                  if (v := _flop_share(u, m)) is not None}
        rows.append(f"| FLOPs of our update as a share of the authors' (pixels, batch "
                    f"{u['batch']}, {capability}) | "
                    + ", ".join(f"{m.upper()} {100 * v:.0f}%" for m, v in shares.items())
                    + " | [training speed](docs/benchmarks/speed.md) |")
    for capability, u in sorted(load_units("state_path").items()):
        r = state_path_ratios(u, "srcp")
        ratio = float(np.median(r))
        rows.append(f"| SRCP's update time against HILP's on states ({capability}, batch "
                    f"{u['batch']}; target ≤ {campaign.STATE_PATH_TARGET:g}×) | {ratio:.2f}× "
                    f"({'met' if ratio <= campaign.STATE_PATH_TARGET else 'not met'}; n = "
                    f"{len(r)} rounds) | [training speed](docs/benchmarks/speed.md) |")
    cells = []
    for method, got in bf16_gate_pairs().items():
        diffs = [b - a for a, b in got.values()]
        cells.append(f"{method.upper()} {mean_ci(diffs)} ({bf16_verdict(diffs)}; "
                     f"n = {len(diffs)})")
    rows.append(f"| bf16 − fp32 zero-shot, paired by seed (walker states, "
                f"{campaign.GATE_STEPS} steps, a CPU with native bf16) | "
                + (", ".join(cells) or "queued: no CPU with native bf16 has run it yet")
                + " | [training speed](docs/benchmarks/speed.md#bf16-quality-gate) |")
    for _, u in sorted(load_units("model_size").items()):
        rows.append(f"| a full-size model file ({u['observations']}), MiB | " + ", ".join(
            f"{r['method'].upper()} {r['file_bytes'] / 2**20:.0f} "
            f"({r['inference_file_bytes'] / 2**20:.0f} with `include_optimizer=False`)"
            for r in u["rows"]) + " | [the agent](docs/agent.md#save-load-and-their-safety) |")
    for capability, u in sorted(load_units("soak").items()):
        rows.append(f"| resident memory over {u['steps']} tiny SRCP pixel steps ({capability}) "
                    f"| {100 * u['growth_after_warmup']:+.2f}% after the warm-up (bound "
                    f"{100 * u['max_growth']:.0f}%), losses "
                    f"{'finite' if u['losses_finite'] else '**not finite**'} | "
                    "[soak](docs/benchmarks/soak.md) |")
    twins, timed = load_units("twin_states"), load_units("twin_timing")
    for method in TWIN_METHODS:
        done = [u for u in twins.values() if u["method"] == method]
        timed_gap = [_avg(timed[k]["ours"]) - _avg(twins[k]["theirs"]) for k in sorted(twins)
                     if k in timed and twins[k]["method"] == method]
        if not done:
            continue
        tasks = sorted(done[0]["ours"])
        diff = [np.mean([u["ours"][t] - u["theirs"][t] for t in tasks]) for u in done]
        ours = [np.mean([u["ours"][t] for t in tasks]) for u in done]
        theirs = [np.mean([u["theirs"][t] for t in tasks]) for u in done]
        ours_is = " (`phi_targets_in_loss=False`)" if timed_gap else ""
        rows.append(f"| {method.upper()} trained beside the authors' on the same batches "
                    f"(walker states, {done[0]['steps']} steps) | ours{ours_is} {mean_ci(ours)}, "
                    f"theirs {mean_ci(theirs)}, paired difference {mean_ci(diff)} "
                    f"(n = {len(done)} seed{'s' * (len(done) > 1)})"
                    + (f"; against our own training's spread under a control "
                       f"perturbation, {test['se']:+.1f} SE (n = {test['n_controls']})"
                       if (test := gap_against_controls(method)) else "")
                    + (f"; ours with the authors' target timing (`phi_targets_in_loss=True`, "
                       f"the default) − theirs: {mean_ci(timed_gap)} (n = {len(timed_gap)})"
                       if timed_gap else "")
                    + " | [twins](docs/benchmarks/twin.md) |")
    fp32, timed = _pixel_twins(load_units("twin_pixels"))
    if fp32:
        ours, theirs = [_avg(u["ours"]) for u in fp32], [_avg(u["theirs"]) for u in fp32]
        rows.append(f"| SRCP trained beside the authors' on the same batches (walker RND "
                    f"pixels, {fp32[0]['steps']} steps) | ours (`phi_targets_in_loss=False`) "
                    f"{mean_ci(ours)}, theirs "
                    f"{mean_ci(theirs)}, paired difference "
                    f"{mean_ci(np.subtract(ours, theirs))} (n = {len(fp32)} seeds)"
                    + (f"; ours with the authors' target timing (the default) − theirs: "
                       f"{mean_ci([p - t for p, _, t in timed.values()])} (n = {len(timed)})"
                       if timed else "") + " | [twins](docs/benchmarks/twin.md) |")
    bf16, _ = _pixel_bf16(load_units("twin_pixels"))
    if fp32 and bf16:
        diffs = _bf16_diffs(fp32, bf16)
        rows.append(f"| ours in bf16 against ours in fp32 on the same pixel batches (walker "
                    f"RND pixels, {fp32[0]['steps']} steps) | bf16 − fp32 {mean_ci(diffs)} "
                    f"(n = {len(diffs)} seeds); bf16 on pixels "
                    f"{bf16_pixels_verdict(fp32, bf16)} | [twins](docs/benchmarks/twin.md) |")
    curves = [u for k, u in load_units("pixel_curves").items()
              if k not in ("random", "step_time")]
    redo = sum(not campaign.curve_current(u) for u in curves)
    planned = sum(len(b) for b in campaign.curve_plan(campaign.curve_methods()).values())
    rows.append(f"| Pixel learning curves (SRCP, HILP, FB, every {campaign.CURVE_BUDGETS[0]} "
                f"steps up to {campaign.CURVE_BUDGETS[-1]} or about "
                f"{campaign.CURVE_HOURS:.0f} h of one core; {campaign.CURVE_EPISODES} "
                f"episodes per task) | {len(curves) - redo} of {planned} budgets"
                + (f" ({redo} more to evaluate again with {campaign.CURVE_EPISODES} episodes)"
                   if redo else "") + " | [pixels](docs/benchmarks/pixels.md) |")
    budget = campaign.table_budget()
    status = ("waits for the curves" if budget is None and not campaign.curves_complete() else
              "skipped: no method clearly above random at any budget" if budget is None else
              f"at {budget} steps: {len(load_units('pixel_table'))} of "
              f"{len(campaign.TABLE_SEEDS) * len(campaign.CURVE_METHODS)} runs")
    rows.append("| Pixel table (SRCP, HILP, FB, 3 seeds, clean and `color_hard`) at the first "
                f"budget where a method leaves random | {status} | "
                "[pixels](docs/benchmarks/pixels.md) |")
    by_budget, randoms = _confirmation()
    for steps, at in by_budget.items():
        done = {m: [_avg(u["returns"]) for u in at if u["arm"] == m] for m in TWIN_METHODS}
        done = {m: v for m, v in done.items() if v}
        if not done:
            continue
        rows.append(f"| SRCP, HILP and FB zero-shot (walker states, {steps} steps, "
                    "zero_shot_small.py's protocol) | " + ", ".join(
                        f"{m.upper()} {mean_ci(v)} (n = {len(v)})" for m, v in done.items())
                    + (f"; random actions {mean_ci([_avg(u['returns']) for u in randoms])} "
                       f"(n = {len(randoms)})" if randoms else "")
                    + " | [zero-shot: SRCP, HILP, FB](docs/benchmarks/zero-shot-small.md) |")
    presets = load_units("methods")
    done = {u["method"] for u in presets.values()}
    rows.append(f"| every other preset of the paper's tables (walker states, "
                f"{campaign.PRESET_STEPS} steps, {len(campaign.PRESET_SEEDS)} seeds) | "
                f"{len(presets)} of {len(campaign.TABLE_PRESETS) * len(campaign.PRESET_SEEDS)}"
                f" runs ({len(done)} presets); the ranking with SRCP, HILP and FB on the "
                "page | [every method](docs/benchmarks/methods.md) |")
    expl = load_units("exploration")
    import exploration

    cover = [u for u in expl.values() if "share" in u]
    best = {d: max((u for u in cover if u["domain"] == d), key=lambda u: u["share"])
            for d in dict.fromkeys(u["domain"] for u in cover)}
    n_cover = len(exploration.DOMAINS) * len(exploration.COVERAGE_AGENTS)
    n_runs = (len(exploration.DOMAINS) * len(exploration.DOWNSTREAM_DATA)
              * len(exploration.DOWNSTREAM_METHODS) * len(exploration.SEEDS))
    rows.append(f"| exploration agents' coverage ({exploration.STEPS} env steps per "
                "dataset, states) and SRCP, HILP on their data | most coverage: "
                + (", ".join(f"{d} {u['agent']} {u['share']:.1%}" for d, u in best.items())
                   or "none yet")
                + f" ({len(cover)} of {n_cover} datasets); "
                f"{sum('returns' in u for u in expl.values())} of {n_runs} downstream "
                "runs | [exploration data](docs/benchmarks/exploration.md) |")
    import stability

    stab = load_units("stability")
    n_screen = len(stability.VARIANTS) * len(stability.SCREEN_SEEDS)
    screen = stability.screen_summary()
    verdict = ""
    if screen is not None:
        best = max((v for v in screen if v != "srcp"), key=lambda v: screen[v]["return"])
        verdict = (f"; screen (walker states, {stability.SCREEN_STEPS} steps, "
                   f"n = {len(stability.SCREEN_SEEDS)} seeds): SRCP "
                   f"{screen['srcp']['return']:.1f}, best variant `{best}` "
                   f"{screen[best]['return']:.1f}"
                   + (", none above SRCP" if screen[best]["return"] <= screen["srcp"]["return"]
                      else ""))
    arms = stability.confirm_arms()
    landed = sum(k.startswith('confirm_') for k in stab)
    # The confirmation's size is the screen's choice: unknown while a screen unit is pending.
    if arms is None:
        confirm = f"{landed} confirmation runs (their number waits for the screen)"
    else:
        planned = len(arms) * len(stability.CONFIRM_SEEDS) * len(stability.CONFIRM_BUDGETS)
        confirm = f"{landed} of {planned} confirmation runs"
    rows.append(f"| φ/ψ stability: diagnosis, variants' screen, confirmation | "
                f"{sum(k.startswith('diagnose_') for k in stab)} of "
                f"{sum(u.name.startswith('diagnose_') for u in stability.units(campaign.Unit))}"
                " diagnoses, "
                f"{sum(k.startswith('screen_') for k in stab)} of {n_screen} screen runs, "
                f"{confirm}{verdict}{_verdict_cell()} | "
                "[stability](docs/benchmarks/stability.md) |")
    return "\n".join(rows) + "\n"


def _verdict_cell() -> str:
    """The confirmation's verdict for the README's stability row ("" until it is complete)."""
    import stability

    verdict = stability.confirmation_verdict()
    if verdict is None:
        return ""
    cells = [f"`{v}` − SRCP {r['diff']:+.1f} [{r['lo']:+.1f}, {r['hi']:+.1f}] (n = "
             f"{len(stability.CONFIRM_SEEDS)})" for v, r in verdict["variants"].items()]
    supported = verdict["supported"]
    return (f"; confirmation at {verdict['budget']} steps: " + ", ".join(cells) + ": "
            + (f"**`{supported}` helps** (joins the pixel curves)" if supported
               else "**no variant helped**"))


RENDERERS: dict[str, Callable[[], str]] = {
    "readme_summary": render_readme_summary,
    "twin_states": render_twin_states, "twin_why": render_twin_why,
    "equivalence": render_equivalence, "env_throughput": render_env_throughput,
    "speed": render_speed, "methods": render_methods, "soak": render_soak,
    "exploration": render_exploration, "roofline": render_roofline,
    "state_path": render_state_path, "bf16_gate": render_bf16_gate,
    "model_size": render_model_size, "compile": render_compile,
    "equivalence_long": render_equivalence_long,
    "twin_pixels": render_twin_pixels, "pixel_curves": render_pixel_curves,
    "pixel_table": render_pixel_table,
    "stability_diagnosis": render_stability_diagnosis,
    "stability_screen": render_stability_screen,
    "stability_confirm": render_stability_confirm,
    "zero_shot_small": render_zero_shot_small}


def render_page(text: str) -> str:
    def replace(m: re.Match) -> str:
        name = m["name"]
        if name not in RENDERERS:
            raise ValueError(f"unknown results block {name!r}; known: {sorted(RENDERERS)}")
        return m.group(1) + RENDERERS[name]() + m.group(4)

    return BLOCK.sub(replace, text)


def render_pages(check: bool = False, skip: list[Path] = ()) -> list[Path]:
    """Render every page's blocks; the pages that changed (with ``check``: that would)."""
    from srcp_gym.atomic import write_text_atomic

    changed = []
    _DRAW["on"] = not check
    try:
        for page in PAGES:
            if not page.exists() or page in skip:
                continue
            old = page.read_text()
            new = render_page(old)
            if new != old:
                changed.append(page)
                if not check:
                    write_text_atomic(page, new)
    finally:
        _DRAW["on"] = True
    return changed


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--check", action="store_true",
                   help="write nothing; exit 1 if a page differs from its rendering")
    p.add_argument("--skip", nargs="*", type=Path, default=[], help="pages to leave alone")
    args = p.parse_args(argv)
    changed = render_pages(check=args.check, skip=[s.resolve() for s in args.skip])
    for page in changed:
        print(f"{'differs' if args.check else 'rendered'}: {shown(page)}")
    for figure in dict.fromkeys(FIGURES):  # commit_unit adds them with the pages
        print(f"rendered: {shown(figure)}")
    if args.check and changed:
        raise SystemExit("pages differ from benchmarks/results/: run "
                         "`python benchmarks/results.py` and commit them")


if __name__ == "__main__":
    main()
