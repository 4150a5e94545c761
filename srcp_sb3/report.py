"""`srcp report`: the results table, a bar chart per task and method, learning curves, saliency."""

from __future__ import annotations

import csv
import json
import os
import shutil
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from srcp_gym.atomic import atomic_path, write_text_atomic

from .analysis import pyplot
from .evaluation import ZeroShotResult, aggregate, seeds_per_method, to_csv, to_markdown

#: What the logged losses are, for the learning-curves caption.
LOSS_MEANINGS = {
    "rep_loss": "the saliency-dynamics (ICM) loss that trains the encoder",
    "phi_loss": "HILP's φ value loss", "sf_loss": "the successor-feature (ψ) TD loss",
    "fb_loss": "FB's forward-backward TD loss", "ortho_loss": "FB's orthonormality loss",
    "actor_loss": "the actor's loss (−Q, plus the consistency terms for SRCP)",
    "q_loss": "the actor's −Q/|Q| term", "bc_loss": "the conditional consistency loss",
    "bc_uncond_loss":
    "the unconditional consistency loss", "taco_loss": "TACO's temporal contrastive loss",
}


def _save(fig, path: Path) -> Path:
    with atomic_path(path, keep_suffix=True) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
    return path


def bar_chart(table, path: Path) -> Path:
    plt = pyplot()
    spread = max(seeds_per_method(table).values(), default=0) > 1
    methods = sorted(table)
    keys = sorted({k for per in table.values() for k in per})
    x = np.arange(len(keys))
    width = 0.8 / max(1, len(methods))
    from .statistics import method_colors

    colors = method_colors(methods)
    fig, ax = plt.subplots(figsize=(max(5, 1.3 * len(keys), 0.35 * len(keys) * len(methods)),
                                    3.2))
    for i, m in enumerate(methods):
        means = [np.mean(table[m].get(k, [np.nan])) for k in keys]
        stds = [np.std(table[m].get(k, [np.nan])) for k in keys] if spread else None
        ax.bar(x + i * width, means, width, yerr=stds, capsize=2, label=m, color=colors[m])
    ax.set_xticks(x + width * (len(methods) - 1) / 2)
    ax.set_xticklabels([f"{d}\n{t}" for d, t in keys], fontsize=7)
    ax.set_ylabel("episode return")
    ax.set_title("Zero-shot return per task " + ("(mean ± std over seeds)" if spread else
                                                 "(one seed: no spread to show)"), fontsize=9)
    ax.legend(fontsize=7, ncol=2 if len(methods) > 6 else 1)
    result = _save(fig, path)
    plt.close(fig)
    return result


def read_progress(run_dir: Path) -> dict[str, np.ndarray]:
    """The SB3 CSV log of a run, ``progress.csv`` (a resume continues it)."""
    path = Path(run_dir) / "progress.csv"
    rows = []
    if path.exists():
        with path.open() as f:
            rows = list(csv.DictReader(f))
    cols: dict[str, list[float]] = {}
    for row in rows:
        for k, v in row.items():
            if k is None:  # values beyond the header (a log some other writer appended to)
                continue
            try:
                cols.setdefault(k, []).append(float(v) if v not in ("", None) else np.nan)
            except ValueError:
                continue
    return {k: np.asarray(v) for k, v in cols.items()}


def _run_group(run_dir: Path) -> str:
    """Runs of one method share a colour: the method from config.json, else the folder."""
    try:
        return str(json.loads((run_dir / "config.json").read_text())["method"])
    except (OSError, ValueError, KeyError, TypeError):
        return run_dir.name


def learning_curves(run_dirs: Sequence[Path], path: Path) -> Path | None:
    logs = {Path(d).name: read_progress(Path(d)) for d in run_dirs}
    logs = {k: v for k, v in logs.items() if "time/total_timesteps" in v}
    if not logs:
        return None
    group = {Path(d).name: _run_group(Path(d)) for d in run_dirs}
    keys = sorted({k for v in logs.values() for k in v
                   if (k.startswith("train/") and "loss" in k) or k.startswith("eval/")})
    if not keys:
        return None
    plt = pyplot()
    ncol = min(3, len(keys))
    nrow = -(-len(keys) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.4 * ncol, 2.4 * nrow), squeeze=False)
    # One colour per method in every panel (panels hold different subsets of the runs).
    groups = sorted({group[name] for name in logs})
    colors = {g: f"C{i % 10}" for i, g in enumerate(groups)}
    for ax, key in zip(axes.flat, keys):
        for name, log in logs.items():
            if key in log:
                steps = log["time/total_timesteps"]
                ok = ~np.isnan(log[key])
                marker = "." if ok.sum() < 30 else None  # a short run is a few points
                ax.plot(steps[ok], log[key][ok], color=colors[group[name]], lw=1, alpha=0.8,
                        marker=marker)
        ax.set_title(key, fontsize=8)
        ax.set_xlabel("gradient step", fontsize=7)
        ax.set_ylabel(key.split("/", 1)[-1], fontsize=7)
        ax.tick_params(labelsize=6)
    for ax in list(axes.flat)[len(keys):]:
        ax.axis("off")
    handles = [plt.Line2D([], [], color=c, lw=1.5) for c in colors.values()]
    fig.legend(handles, list(colors), loc="lower center", ncol=min(6, len(colors)), fontsize=7,
               frameon=False)
    fig.tight_layout(rect=(0, 0.04 + 0.02 * (len(colors) // 7), 1, 1))
    result = _save(fig, path)
    plt.close(fig)
    return result


def settings_table(results: Sequence[ZeroShotResult]) -> str:
    """How each method was trained and evaluated: gradient steps, protocol, actions,
    rounds × episodes, inference."""
    rows = sorted({(r.method, str(r.meta.get("steps", "?")), r.protocol, r.mode,
                    f"{r.n_rounds} × {r.n_episodes}",
                    str(r.n_inference) if r.protocol == "reward" else "–",
                    ", ".join(f"{k}={v}" for k, v in sorted(r.settings.items())) or "–")
                   for r in results})
    lines = ["| method | gradient steps | protocol | actions | rounds × episodes per task | "
             "inference transitions | options |", "| --- | --- | --- | --- | --- | --- | --- |"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def episode_lengths(results: Sequence[ZeroShotResult]) -> dict[tuple[str, str], int]:
    """The episode length of each (domain, task) row, from the results themselves (a result
    of ``--max-episode-steps 5`` scores out of 5, not the domain's 1000); a row pooling
    several lengths is refused."""
    import srcp_gym

    seen: dict[tuple[str, str], set[int]] = {}
    for r in results:
        full = srcp_gym.DOMAINS[r.domain].steps_per_episode()
        steps = int(r.meta.get("episode_steps") or full)
        for task in r.returns:
            seen.setdefault((r.domain, r.label(task)), set()).add(steps)
    mixed = {k: v for k, v in seen.items() if len(v) > 1}
    if mixed:
        (domain, task), lengths = sorted(mixed.items())[0]
        both = " and ".join(map(str, sorted(lengths)))
        raise ValueError(f"{domain} {task} pools episodes of {both} steps in one row: report "
                         "results of one episode length together.")
    return {k: next(iter(v)) for k, v in seen.items()}


def _lengths_note(lengths: dict[tuple[str, str], int]) -> str:
    per_domain = sorted({(d, n) for (d, _), n in lengths.items()})
    return "Episode length: " + ", ".join(f"{d} {n} steps" for d, n in per_domain) + "."


def aggregate_section(table, out: Path, lengths: dict[tuple[str, str], int]) -> list[str]:
    """IQM / mean / median / optimality gap over tasks × seeds with stratified-bootstrap
    intervals, probability of improvement, and performance profiles (rliable); one table
    per domain (a walker and a cheetah run are not two runs of one method)."""
    try:
        import rliable  # noqa: F401
    except ImportError:
        return ["## Aggregate metrics", "",
                "Not computed: they need rliable (`pip install 'srcp[stats]'`).", ""]
    domains = sorted({d for per in table.values() for d, _ in per})
    lines = ["## Aggregate metrics", ""]
    for domain in domains:
        part = {m: {k: v for k, v in per.items() if k[0] == domain} for m, per in table.items()}
        part = {m: per for m, per in part.items() if per}
        name = "performance_profiles.png" if len(domains) == 1 else \
            f"performance_profiles_{domain}.png"
        lines += ([f"### {domain}", ""] if len(domains) > 1 else []) + \
            _aggregate_lines(part, out / name, lengths)
    return lines


def _aggregate_lines(table, picture: Path, lengths: dict[tuple[str, str], int]) -> list[str]:
    from .statistics import aggregate_table, normalized_scores, plot_performance_profiles

    max_returns = {k: float(lengths[k]) for per in table.values() for k in per}
    try:
        scores = normalized_scores(table, max_returns)
    except ValueError as exc:  # e.g. methods evaluated on different tasks
        return [f"Not computed: {exc}", ""]
    if not all(np.isfinite(s).all() for s in scores.values()):
        return ["Not computed: some returns are not finite (NaN or infinite).", ""]
    note = ("Scores: return ÷ the task's maximum return (episode length × 1: "
            + ", ".join(sorted({f"{d} {int(v)}" for (d, _), v in max_returns.items()})) + ").")
    if max(seeds_per_method(table).values(), default=0) < 2:
        return ["Not computed: the intervals need more than one seed per method (each method "
                "here has one).", ""]
    reference = "srcp" if "srcp" in scores else None
    plot_performance_profiles(scores, picture, note)
    return ["Over all tasks × seeds of each method, with 95% stratified-bootstrap intervals "
            "(rliable); optimality gap: lower is better."
            + (" P(srcp > method): rliable's probability of improvement." if reference
               else ""), "", aggregate_table(scores, reference), note, "",
            f"![performance profiles]({picture.name})", ""]


def _spread_note(table) -> str:
    """The seeds behind each method's cells, per domain: runs of two domains are not two
    seeds of one method."""
    seeds = {(m, d): max(len(v) for (dd, _), v in per.items() if dd == d)
             for m, per in table.items() for d, _ in per}
    several = len({d for _, d in seeds}) > 1
    if max(seeds.values(), default=0) > 1:
        return ("Mean ± std over seeds (" + ", ".join(
            f"{m} on {d}: n = {n}" if several else f"{m}: n = {n}"
            for (m, d), n in sorted(seeds.items())) + ").")
    return "One seed per method: each cell is that seed's mean return, with no spread to show."


def _not_finite_note(table) -> str:
    """Cells whose mean is NaN or infinite, said (and warned) rather than left as 'nan'."""
    bad = sorted(f"{m} {d} {t}" for m, per in table.items() for (d, t), v in per.items()
                 if not np.isfinite(np.mean(v)))
    if not bad:
        return ""
    text = f"Not finite (NaN or infinite returns in the result files): {', '.join(bad)}."
    warnings.warn(text, stacklevel=3)
    return text


def _difference_from_clean(clean, other) -> str:
    """Per-task differences of the method means (3 decimals): tables that agree at one
    decimal still show how far the distraction moved the returns."""
    parts = []
    for m in sorted(set(clean) & set(other)):
        for key in sorted(set(clean[m]) & set(other[m])):
            parts.append(f"{m} {key[1]} {np.mean(other[m][key]) - np.mean(clean[m][key]):+.3f}")
    return ("Distracted − clean, per method and task: " + ", ".join(parts) + ".") if parts else ""


def write_report(paths: Sequence[str | os.PathLike], out: str | os.PathLike,
                 preamble: str | None = None,
                 pictures: Sequence[tuple[str | os.PathLike, str]] = (),
                 labels: Mapping[str | os.PathLike, str] | None = None) -> Path:
    """Build `out/report.md` from result JSON files and/or run folders holding them.

    ``preamble`` is said first (e.g. that this is a smoke run, and its budget); ``pictures``
    are ``(file, caption)`` pairs copied next to the report and embedded at its end;
    ``labels`` names the column of a run folder's results (runs of one method with other
    settings, e.g. a sweep's cells, are then not pooled as seeds)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    named: list[Path] = []  # files the user named: each must be a result
    found: list[Path] = []  # files found in run folders: configs etc. are skipped
    run_dirs: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            run_dirs.append(p)
            found += sorted(p.glob("eval/*.json")) + sorted(p.glob("*.json"))
        elif p.suffix == ".json":
            named.append(p)
        else:
            raise FileNotFoundError(f"{p} is neither a run folder nor a result .json file.")
    results = [ZeroShotResult.load(f) for f in named]  # raises, naming the file
    skipped = []
    label_of = {Path(k).resolve(): v for k, v in (labels or {}).items()}
    for f in found:
        try:
            r = ZeroShotResult.load(f)
        except ValueError:
            if f.parent.name == "eval":
                skipped.append(f)  # config.json etc. beside eval/ are not results
            continue
        folder = (f.parent.parent if f.parent.name == "eval" else f.parent).resolve()
        r.method = label_of.get(folder, r.method)
        results.append(r)
    if skipped:
        warnings.warn(f"Skipped {len(skipped)} unreadable result file(s): "
                      + ", ".join(map(str, skipped)), stacklevel=2)
    empty = [f for f, r in zip(named, results, strict=False) if not r.returns]
    if empty:
        raise ValueError(f"{empty[0]} holds no returns (no task was evaluated): nothing to "
                         "report; evaluate it again with `srcp eval`.")
    results = [r for r in results if r.returns]
    if not results:
        raise ValueError(
            f"No zero-shot results found in {[str(p) for p in paths]}; run `srcp eval` first."
        )
    # One table per DMC-GB distraction (as the paper's DMC-GB table); the clean one first.
    by_distraction: dict[str, list[ZeroShotResult]] = {}
    for r in results:
        by_distraction.setdefault(r.settings.get("distraction"), []).append(r)
    clean = by_distraction.pop(None, [])
    lengths = episode_lengths(results)  # before any table: a mixed row is refused
    table = aggregate(clean or results)
    (out / "results.csv").write_text(to_csv(table))
    runs = sorted({f"{r.method}/{r.domain}/{r.dataset}/seed{r.seed}" for r in results})
    lines = ["# SRCP zero-shot report", "", *([preamble, ""] if preamble else []),
             f"{len(results)} result file(s) of {len(runs)} trained run(s): "
             + ", ".join(runs) + ".", "",
             "## Returns", "", _spread_note(table), "", to_markdown(table),
             _lengths_note(lengths), ""]
    bad = _not_finite_note(table)
    lines += [bad, ""] if bad else []
    for name, group in sorted(by_distraction.items()):
        distracted = aggregate(group)
        (out / f"results_{name}.csv").write_text(to_csv(distracted))
        lines += [f"## Returns under distraction {name}", "",
                  "The same models, evaluated with the distraction; z is inferred from the "
                  "clean dataset.", "", to_markdown(distracted), "",
                  _difference_from_clean(table, distracted), ""]
    lines += aggregate_section(table, out, lengths)
    lines += ["## Evaluation settings", "", settings_table(results), ""]
    bar_chart(table, out / "returns.png")
    lines += ["The clean returns per task and method as bars (error bars: the std over seeds, "
              "where there is more than one).", "", "![returns per task](returns.png)", ""]
    success = aggregate([r for r in results if r.success], metric="success")
    if success:
        (out / "goal_success.csv").write_text(to_csv(success))
        lines += ["## Goal reaching", "",
                  "Share of episodes (%) that came within the goal radius, mean ± std over seeds.",
                  "", to_markdown(success), ""]
    curves = learning_curves(run_dirs, out / "learning_curves.png")
    if curves:
        logged = sorted({k.split("/", 1)[1] for d in run_dirs for k in read_progress(d)
                         if k.startswith("train/") and k.split("/", 1)[1] in LOSS_MEANINGS})
        lines += ["## Training", "",
                  "Each panel is one logged value against gradient steps (SB3's log: the mean "
                  "over each log interval), one colour per method"
                  + (": " + "; ".join(f"{k} is {LOSS_MEANINGS[k]}" for k in logged)
                     if logged else "") + ".", "", "![learning curves](learning_curves.png)", ""]
    for d in run_dirs:
        pic = d / "saliency.png"
        if pic.exists():
            target = out / f"saliency_{d.name}.png"
            shutil.copyfile(pic, target)
            lines += [f"## Saliency ({d.name})", "",
                      "Observation, saliency mask (top 10% of |guided backprop| per frame) and "
                      "attention heatmap for dataset frames.", "",
                      f"![saliency]({target.name})", ""]
    from .analysis import report_sections

    lines += report_sections(run_dirs, out)
    for picture, caption in pictures:
        picture = Path(picture)
        if picture.exists():
            shutil.copyfile(picture, out / picture.name)
            lines += [f"## {caption}", "", f"![{caption}]({picture.name})", ""]
    return write_text_atomic(out / "report.md", "\n".join(lines))
