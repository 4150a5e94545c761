"""Representation and protocol analyses of a run (the paper's figures beyond the tables).

One module per analysis: ``probe`` (linear probe of the encoder onto the physics state),
``value`` (value–return Spearman correlations), ``budget`` (return against the inference
budget). Each writes JSON plus PNG under ``<run>/analysis/``.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from srcp_gym.atomic import save_figure  # noqa: F401  (re-exported for the analyses)

ANALYSIS_DIR = "analysis"


def analysis_dir(run: str | os.PathLike) -> Path:
    """``<run>/analysis`` (created)."""
    out = Path(run) / ANALYSIS_DIR
    out.mkdir(parents=True, exist_ok=True)
    return out


def pyplot():
    """matplotlib's pyplot on the headless Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def report_sections(run_dirs: Sequence[Path], out: Path) -> list[str]:
    """Markdown for ``srcp report``: the analyses found in ``<run>/analysis/`` (probe curves
    of all runs in one figure, value–return correlations, inference budgets), pictures
    copied or drawn into ``out``."""
    import json
    import shutil

    lines: list[str] = []
    probes = [json.loads(p.read_text()) for d in run_dirs
              if (p := Path(d) / "analysis" / "probe.json").exists()]
    if probes:
        from .probe import plot_probe_curves

        plot_probe_curves(probes, out / "probe.png")
        lines += ["## Linear probe of the encoder", "",
                  "Validation MSE of a linear map f(o) → physics state (standardised; 1 = no "
                  "better than the mean), on held-out episodes.", "",
                  "| run | method | steps | validation MSE (final) | best (at iteration) "
                  "| train / validation frames |", "| --- | --- | --- | --- | --- | --- |"]
        for r in probes:
            best = int(np.argmin(r["val_mse"]))
            lines.append(f"| {Path(r['run']).name} | {r['method']} | {r['steps']} | "
                         f"{r['final_val_mse']:.4f} | {r['val_mse'][best]:.4f} "
                         f"({r['iterations'][best]}) | {r['n_train']} / {r['n_val']} |")
        if any(r["final_val_mse"] > 1 for r in probes):
            lines += ["", "A final MSE above 1 is worse than predicting the mean on the held-out "
                      "episodes: the probe fits its training frames but not new ones (too few "
                      "frames for the feature size, or an encoder that has learned little). "
                      "Where the best value comes early and the curve then rises, the probe "
                      "overfits."]
        lines += ["", "![probe](probe.png)", ""]
    values = [(Path(d), p) for d in run_dirs for p in sorted((Path(d) / "analysis")
                                                            .glob("value_*.json"))]
    if values:
        lines += ["## Value and return", "",
                  "Spearman correlation of trajectory return with the mean predicted reward "
                  "φ(s′)ᵀz and with the mean predicted value ψ(s, a, z)ᵀz.", "",
                  "| run | method | task | trajectories | ρ(return, reward) | ρ(return, value) |",
                  "| --- | --- | --- | --- | --- | --- |"]
        pictures = []
        for d, p in values:
            r = json.loads(p.read_text())

            def fmt(v):
                return "n/a" if v is None else f"{v:+.3f}"

            lines.append(f"| {d.name} | {r['method']} | {r['task']} | {len(r['trajectories'])}"
                         f" | {fmt(r['spearman_reward'])} | {fmt(r['spearman_value'])} |")
            png = p.with_suffix(".png")
            if png.exists():
                target = out / f"{p.stem}_{d.name}.png"
                shutil.copyfile(png, target)
                pictures.append(f"![{p.stem} {d.name}]({target.name})")
        lines += ["", *pictures, ""]
    for d in run_dirs:
        budget = Path(d) / "analysis" / "budget.json"
        if budget.exists():
            r = json.loads(budget.read_text())
            lines += [f"## Inference budget ({Path(d).name}, {r['method']})", "",
                      "| task | " + " | ".join(str(b) for b in r["budgets"]) + " |",
                      "| --- | " + " | ".join("---" for _ in r["budgets"]) + " |"]
            for task, row in r["tasks"].items():
                lines.append(f"| {task} | " + " | ".join(f"{m:.1f}" for m in row["mean"]) + " |")
            png = budget.with_suffix(".png")
            if png.exists():
                target = out / f"budget_{Path(d).name}.png"
                shutil.copyfile(png, target)
                lines += ["", f"![budget]({target.name})"]
            lines.append("")
    return lines
