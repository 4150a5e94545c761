"""Why SRCP's φ and ψ losses grow without bound, and SRCP variants that might stay bounded.

Campaign units (``benchmarks/campaign.py``), one result file each under
``benchmarks/results/stability/``:

1. **Diagnosis** (``diagnose_<obs>_<method>_s0``): SRCP and SRCP w/o SE trained on walker
   states (zero_shot_small.py's sizes, 3000 steps) and pixels (the pixel twins' sizes, 1000
   steps; there also :data:`PIXEL_DIAGNOSED_VARIANTS`); every step's φ and ψ losses, and
   every ``DIAG_EVERY`` steps the quantities of :mod:`srcp_sb3.analysis.stability` on a
   fixed probe batch (the encoding's norm, variance, saturation and drift, φ's norm and gap
   to its target, HILP's running mean, the values, the TD error, the advantage weights, ψ's
   norm).
2. **Screen** (``screen_<variant>_s<seed>``): each variant of :data:`VARIANTS` (one setting
   each, off by default in SRCP) with zero_shot_small.py's protocol: walker states, 3 seeds,
   3000 steps, z from 10,000 labelled transitions, 5 episodes per task.
3. **Confirmation** (``confirm_<arm>_s<seed>_<steps>``), listed once the screen is complete:
   the best one or two variants (those whose screen mean beats SRCP's; if none does, the best
   of those that hold φ and ψ below SRCP's) against SRCP, HILP and FB, 5 seeds, the same
   protocol at 3000 and 8000 steps (one run folder per arm and seed, continued from 3000 to
   8000).
4. **Random actions** (``random_s<seed>``): uniform random actions with the same protocol and
   seed, the level no learning gets (the confirmation's and the zero-shot page's reference).

    python benchmarks/campaign.py --only 'stability/*'
    python benchmarks/results.py          # the page's tables and figures from the files
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE / "twin"))

DIAG_EVERY = 10
LOSSES = ("phi_loss", "sf_loss", "rep_loss", "phi_value", "phi_advantage")
#: What screen and confirmation units keep of their logs: φ's and ψ's losses and the scales
#: of what they fit (V, HILP's mean value; Q = ψ·z, the actor's mean Q).
CURVES = ("phi_loss", "sf_loss", "phi_value", "q")
DIAGNOSE = {"states": dict(steps=3000, batch_size=256), "pixels": dict(steps=1000, batch_size=64)}
#: One setting each over SRCP with ``RECORDED_SETTINGS`` ("srcp": none). Chosen by the
#: diagnosis: with the dynamics loss alone, the encoding's per-dimension variance over the
#: batch shrinks (0.26 -> 0.07 in 1000 steps on states) while φ's norm and the values grow.
VARIANTS: dict[str, dict[str, Any]] = {
    "srcp": {},
    "std_floor": {"encoder_std_floor": 0.5},  # keep the encoding's spread (VICReg's term)
    "phi_tau": {"phi_tau": 0.05},  # φ's targets follow 10× faster
    "phi_lr": {"phi_lr_scale": 1.0},  # φ at ψ's learning rate (5× slower)
    "phi_input_norm": {"phi_input_norm": True},  # φ reads the encoding standardised
}
#: Diagnosed on pixels too, beside SRCP and w/o SE: there the encoding's spread collapses
#: ~100× (on states ~4×) and φ grows its output to separate what it reads; these act on
#: that input (φ reads it standardised) or on the collapse itself.
PIXEL_DIAGNOSED_VARIANTS = ("phi_input_norm", "std_floor")
SCREEN_SEEDS = (0, 1, 2)
SCREEN_STEPS = 3000
#: The confirmation: the screen's best variants (see :func:`confirm_arms`) against SRCP,
#: HILP and FB, 5 seeds, each run evaluated at both budgets.
CONFIRM_SEEDS = (0, 1, 2, 3, 4)
CONFIRM_BUDGETS = (3000, 8000)
CONFIRM_BASELINES = ("srcp", "hilp", "fb")
CHECKPOINT_EVERY = 250  # ~5 min of SRCP on one core


# --- data and models ----------------------------------------------------------------------

def states_data(work: Path) -> Path:
    """zero_shot_small.py's data: 100 random-skill walker episodes (states)."""
    from srcp_gym.datasets.collect import collect

    data = work / "stability" / "data" / "walker" / "random_skill"
    collect("walker", "random_skill", 100, out=data, progress=False)
    return data


def pixels_data(work: Path) -> Any:
    """The pixel twins' data: 30,000 RND walker transitions, fast look."""
    import loss_curves

    return loss_curves.load_data(str(work / "twin_pixels"), 30_000)


def build(obs: str, arm: str, dataset: Any, seed: int) -> Any:
    """The diagnosis's model: ``arm`` a method, or a variant of :data:`VARIANTS` (SRCP with
    its setting)."""
    from zero_shot_small import RECORDED_SETTINGS

    from srcp_sb3 import SRCP
    from srcp_sb3.methods import method_kwargs

    if obs == "states":
        from zero_shot_small import SMALL_NETWORKS

        kwargs = dict(SMALL_NETWORKS)
    else:
        import loss_curves

        kwargs = loss_curves.our_policy_kwargs(256)
    return SRCP("MlpPolicy" if obs == "states" else "CnnPolicy", None, dataset=dataset,
                batch_size=DIAGNOSE[obs]["batch_size"], seed=seed, device="cpu",
                precision="fp32", prefetch=False, policy_kwargs=kwargs,
                **{**method_kwargs("srcp" if arm in VARIANTS else arm), **RECORDED_SETTINGS,
                   **VARIANTS.get(arm, {})})


def diagnose(obs: str, method: str, seed: int = 0):
    """The unit's function: train ``method`` (or a variant of :data:`VARIANTS`) with the
    diagnostics; checkpoints every 500 steps."""
    def run(work: Path) -> dict[str, Any]:
        import torch

        from srcp_gym.atomic import write_json_atomic
        from srcp_sb3 import SRCP
        from srcp_sb3.analysis.stability import probe_batch, representation_diagnostics

        torch.set_num_threads(1)
        if obs == "states":
            from srcp_sb3.runs import RunConfig, load_run_dataset

            dataset = load_run_dataset(RunConfig(domain="walker", dataset=str(states_data(work)),
                                                 obs_type="states"))
        else:
            dataset = pixels_data(work)
        folder = work / "stability" / f"diagnose_{obs}_{method}_s{seed}"
        folder.mkdir(parents=True, exist_ok=True)
        state = folder / "state.json"
        steps, batch_size = DIAGNOSE[obs]["steps"], DIAGNOSE[obs]["batch_size"]
        rng = np.random.default_rng(seed)
        if state.exists():
            saved = json.loads(state.read_text())
            model = SRCP.load(folder / "model.zip", dataset=dataset, device="cpu")
            rng.bit_generator.state = saved["sampler"]
            rows, diag, start = saved["rows"], saved["diag"], saved["step"]
        else:
            model, rows, diag, start = build(obs, method, dataset, seed), [], [], 0
        probe = probe_batch(model, 256)
        previous = None
        model.policy.set_training_mode(True)
        kwargs = dict(p_randomgoal=model.p_randomgoal, future_discount=model.future_discount,
                      **model.policy.objective.sample_options)
        t0 = time.perf_counter()
        for step in range(start + 1, steps + 1):
            logs = model.train_step(model._batch_to_tensors(
                dataset.sample(batch_size, rng, **kwargs)))
            rows.append([step, *(logs.get(k, float("nan")) for k in LOSSES)])
            if step % DIAG_EVERY == 0 or step == 1:
                model.policy.set_training_mode(False)
                values, previous = representation_diagnostics(model, probe, previous)
                model.policy.set_training_mode(True)
                diag.append({"step": step, **values})
            if step % 500 == 0 and step < steps:
                model._n_updates = model.num_timesteps = step
                model.save(folder / "model.zip")
                write_json_atomic(state, {"step": step, "sampler": rng.bit_generator.state,
                                          "rows": rows, "diag": diag})
        return {"obs_type": obs, "method": method, "settings": VARIANTS.get(method, {}),
                "seed": seed, "steps": steps,
                "batch_size": batch_size, "diag_every": DIAG_EVERY,
                "losses": {"columns": ["step", *LOSSES], "rows": rows[::5]},
                "diagnostics": diag, "train_seconds_this_run": time.perf_counter() - t0}

    return run


def final_means(curve: dict[str, list[float]], names: tuple[str, ...], last: int = 5
                ) -> dict[str, float]:
    """The mean of the last ``last`` logged values of each of ``names`` in a run's
    :func:`loss_curve`."""
    out = {}
    for name in names:
        vals = [v for v in curve[name][-last:] if not np.isnan(v)]
        out[name] = float(np.mean(vals)) if vals else float("nan")
    return out


def loss_curve(progress: Path) -> dict[str, list[float]]:
    """:data:`CURVES` of a run's log (each row the mean over its logging interval), by
    gradient step."""
    import csv

    with open(progress, newline="") as f:
        rows = list(csv.DictReader(f))

    def column(name: str) -> list[float]:
        col = next((c for c in rows[0] if c.split("/")[-1] == name), None) if rows else None
        return [float(r[col]) if col and r.get(col) not in ("", None) else float("nan")
                for r in rows]

    return {"step": column("n_updates"), **{name: column(name) for name in CURVES}}


def curves_record(progress: Path) -> dict[str, Any]:
    """What a screen or confirmation unit keeps of its run's log: the curves, the final φ
    and ψ losses, and the final scales they are read against (V and Q)."""
    curve = loss_curve(progress)
    return {"loss_curve": curve, "final_losses": final_means(curve, ("phi_loss", "sf_loss")),
            "final_scales": final_means(curve, ("phi_value", "q"))}


def refresh_curves(work: Path) -> list[str]:
    """Re-read the curves of committed screen units recorded before :data:`CURVES` had the
    scales, from their run folders' logs (the runs are the same; only what is kept of their
    logs grows): the units rewritten, each marked with the commit that re-read it."""
    import results

    done = []
    for name, unit in results.load_units("stability").items():
        progress = screen_run(work, unit.get("variant", ""), unit.get("seed", -1)) / \
            "progress.csv"
        if (not name.startswith("screen_") or "final_scales" in unit
                or not progress.exists()):
            continue
        unit.update(curves_record(progress),
                    curves_reread={"from": "the run folder's progress.csv",
                                   "git": results.commit_record()})
        results.write_unit("stability", name, unit)
        done.append(name)
    return done


def protocol_args(arm: str, steps: int) -> argparse.Namespace:
    """zero_shot_small.py's protocol (its defaults: walker, batch 256, fp32, one thread,
    5 episodes per task, z from 10,000 transitions) for ``arm``: a variant of
    :data:`VARIANTS` or a baseline method; checkpoints every :data:`CHECKPOINT_EVERY`."""
    from zero_shot_small import build_parser

    args = build_parser().parse_args(["--steps", str(steps),
                                      "--checkpoint-every", str(CHECKPOINT_EVERY)])
    args.hyperparameters = VARIANTS.get(arm, {})
    return args


def screen(variant: str, seed: int):
    """zero_shot_small.py's protocol for one variant and seed."""
    def run(work: Path) -> dict[str, Any]:
        from zero_shot_small import train_and_evaluate

        from srcp_sb3.evaluation import ZeroShotResult

        data = states_data(work)
        args = protocol_args(variant, SCREEN_STEPS)
        seconds, path = train_and_evaluate(args, str(data), "srcp", seed,
                                           str(screen_run(work, variant, seed).parents[1]))
        result = ZeroShotResult.load(path)
        return {"variant": variant, "settings": VARIANTS[variant], "seed": seed,
                "steps": SCREEN_STEPS, "returns": {t: result.mean(t) for t in result.returns},
                "episodes": result.returns, "train_seconds": seconds,
                **curves_record(Path(path).parents[1] / "progress.csv")}

    return run


def screen_summary() -> dict[str, dict[str, float]] | None:
    """Each variant's screen over its seeds: ``return`` (the mean 4-task return), ``phi`` and
    ``psi`` (the mean final φ and ψ losses); None until every screen unit has its file."""
    import results

    units = results.load_units("stability")
    summary = {}
    for variant in VARIANTS:
        done = [units.get(f"screen_{variant}_s{s}") for s in SCREEN_SEEDS]
        if any(u is None for u in done):
            return None
        losses = [u.get("final_losses", {}) for u in done]
        summary[variant] = {
            "return": float(np.mean([np.mean(list(u["returns"].values())) for u in done])),
            "phi": float(np.mean([f.get("phi_loss", np.nan) for f in losses])),
            "psi": float(np.mean([f.get("sf_loss", np.nan) for f in losses]))}
    return summary


def beat_srcp(screen: dict[str, dict[str, float]]) -> list[str]:
    """The variants whose screen mean beats SRCP's, best first (``screen`` as
    :func:`screen_summary` gives it)."""
    return sorted((v for v in VARIANTS if v != "srcp"
                   and screen[v]["return"] > screen["srcp"]["return"]),
                  key=lambda v: -screen[v]["return"])


def confirm_arms() -> list[str] | None:
    """The confirmation's arms, then the baselines: the (at most two) variants whose screen
    mean beats SRCP's, best first; when none does, the best-returning variant among those
    that end with lower φ and ψ losses than SRCP (whether holding them down pays off at
    8000 steps, where SRCP's have grown further, is the question the screen leaves); none
    when no variant does either. None while the screen is incomplete."""
    screen = screen_summary()
    if screen is None:
        return None
    srcp = screen["srcp"]
    variants = sorted((v for v in VARIANTS if v != "srcp"), key=lambda v: -screen[v]["return"])
    arms = beat_srcp(screen)[:2] or [
        v for v in variants
        if screen[v]["phi"] < srcp["phi"] and screen[v]["psi"] < srcp["psi"]][:1]
    return [*arms, *CONFIRM_BASELINES] if arms else []


def confirmation_verdict() -> dict[str, Any] | None:
    """The confirmation's answer at its longest budget, once every seed of the variant(s)
    and of SRCP has landed there: per variant, the paired difference variant − SRCP of the
    4-task average (mean, 95% bootstrap CI over seeds) and whether its final φ and ψ losses
    (means over seeds) end below SRCP's. ``supported`` is the first variant whose CI is above
    0 with both losses below SRCP's (None: no variant helped). None until complete."""
    import results

    from srcp_sb3.statistics import bootstrap_ci

    arms = confirm_arms()
    variants = [a for a in arms or [] if a in VARIANTS and a != "srcp"]
    if not variants:
        return None
    budget, units = CONFIRM_BUDGETS[-1], results.load_units("stability")
    runs = {a: [units.get(f"confirm_{a}_s{s}_{budget}") for s in CONFIRM_SEEDS]
            for a in ("srcp", *variants)}
    if any(u is None for us in runs.values() for u in us):
        return None

    def final(arm: str, loss: str) -> float:
        return float(np.mean([u.get("final_losses", {}).get(loss, np.nan) for u in runs[arm]]))

    verdict: dict[str, Any] = {"budget": budget, "variants": {}, "supported": None}
    for v in variants:
        diff = [results._avg(a["returns"]) - results._avg(b["returns"])
                for a, b in zip(runs[v], runs["srcp"], strict=True)]
        lo, hi = bootstrap_ci(diff)
        bounded = all(final(v, loss) < final("srcp", loss) for loss in ("phi_loss", "sf_loss"))
        verdict["variants"][v] = {"diff": float(np.mean(diff)), "lo": lo, "hi": hi,
                                  "bounded": bounded}
        if verdict["supported"] is None and lo > 0 and bounded:
            verdict["supported"] = v
    return verdict


def screen_run(work: Path, variant: str, seed: int) -> Path:
    """The run folder of one screen unit."""
    return work / "stability" / "screen" / variant / "runs" / f"srcp_s{seed}"


def start_from_screen(work: Path, arm: str, seed: int, folder: Path) -> bool:
    """Start a confirmation run from the screen's run of the same variant and seed, when
    there is one: the same protocol, data and seed at the screen's 3000 steps, so training it
    again would redo the same run. Copied whole, then renamed: a cut-off copy is not a run."""
    source = screen_run(work, arm, seed)
    if folder.exists() or arm not in VARIANTS or not (source / "model.zip").exists():
        return False
    import shutil

    partial = folder.with_name(folder.name + ".copying")
    shutil.rmtree(partial, ignore_errors=True)
    shutil.copytree(source, partial)
    partial.rename(folder)
    return True


def confirm(arm: str, seed: int, budget: int):
    """One arm and seed trained to ``budget`` (continuing its run folder from the smaller
    budget, or from the screen's run of the same variant and seed), then evaluated with
    zero_shot_small.py's protocol."""
    def run(work: Path) -> dict[str, Any]:
        from zero_shot_small import run_config

        from srcp_sb3.evaluation import ZeroShotResult
        from srcp_sb3.runs import evaluate_run, pretrain

        args = protocol_args(arm, budget)
        method = "srcp" if arm in VARIANTS else arm
        folder = work / "stability" / "confirm" / f"{arm}_s{seed}"
        folder.parent.mkdir(parents=True, exist_ok=True)
        from_screen = start_from_screen(work, arm, seed, folder)
        cfg = run_config(args, str(states_data(work)), method, seed)
        t = time.perf_counter()
        pretrain(cfg, folder, resume=(folder / "config.json").exists(), progress_bar=False,
                 verbose=0)
        trained = time.perf_counter() - t
        result = ZeroShotResult.load(evaluate_run(
            folder, n_episodes=args.eval_episodes, n_inference=args.inference_transitions,
            max_episode_steps=args.max_episode_steps, progress_bar=False))
        return {"arm": arm, "method": method, "settings": VARIANTS.get(arm, {}), "seed": seed,
                "steps": budget, "returns": {t: result.mean(t) for t in result.returns},
                "episodes": result.returns, "train_seconds_this_unit": trained,
                "started_from_screen_run": from_screen,
                **curves_record(folder / "progress.csv")}

    return run


def random_actions(seed: int):
    """Uniform random actions evaluated with zero_shot_small.py's protocol for one seed."""
    def run(work: Path) -> dict[str, Any]:
        from zero_shot_small import random_reference

        from srcp_sb3.runs import RunConfig

        args = protocol_args("srcp", SCREEN_STEPS)
        cfg = RunConfig(domain=args.domain, dataset=str(states_data(work)), obs_type="states")
        [result] = random_reference(cfg, [seed], args.eval_episodes, args.max_episode_steps,
                                    work / "stability" / "random")
        return {"arm": "random", "method": "random actions", "seed": seed,
                "returns": {t: result.mean(t) for t in result.returns},
                "episodes": result.returns, "eval_episodes": args.eval_episodes}

    return run


# --- the page's figures and tables (benchmarks/results.py renders them) ---------------------

PANELS = (("phi_loss", "φ loss (HILP value TD)"), ("sf_loss", "ψ loss (SF TD)"),
          ("h_drift", "encoding drift per 10 steps (rel.)"), ("h_dim_var", "encoding variance"),
          ("h_saturated", "tanh units beyond ±0.99"), ("phi_norm", "‖φ1(h)‖"),
          ("phi_target_gap", "‖φ1 − φ̄1‖ on the same h"),
          ("value", "−V1(s, g); dashed: its bound 1/(1 − γ_h)"),
          ("td_error", "|q − V1|"), ("td_relative", "|q − V1| / |V1|"),
          ("running_mean_norm", "‖HILP running mean‖"), ("psi_norm", "‖ψ1(h, a, z)‖"))
ONSET = ("phi_loss", "sf_loss", "h_drift", "h_norm", "h_dim_var", "h_saturated", "value",
         "phi_norm",
         "phi_target_gap", "running_mean_norm", "td_error", "td_relative", "psi_norm")


#: One colour per diagnosed arm, the same in every figure (the screen's variants as there).
DIAGNOSIS_COLORS = {"srcp": "tab:blue", "srcp_no_se": "tab:green",
                    "std_floor": "tab:orange", "phi_input_norm": "tab:purple"}


def _series(unit: dict[str, Any], key: str) -> tuple[np.ndarray, np.ndarray]:
    """One quantity of a diagnosis unit by step; ``td_relative`` (|q − V1| / |V1|), which
    units recorded before the diagnostics logged it lack, from their TD error and value."""
    if key == "td_relative" and "td_relative" not in unit["diagnostics"][0]:
        x, td = _series(unit, "td_error")
        return x, td / np.abs(_series(unit, "value")[1])
    if key in unit["losses"]["columns"]:
        i = unit["losses"]["columns"].index(key)
        rows = np.array(unit["losses"]["rows"], float)
        return rows[:, 0], rows[:, i]
    d = unit["diagnostics"]
    return (np.array([r["step"] for r in d], float),
            np.array([r.get(key, np.nan) for r in d], float))


def onset(x: np.ndarray, y: np.ndarray, after: int = 100, factor: float = 2.0) -> str:
    """When |y| leaves its level at step ``after`` for good: the first later step from which
    it stays above ``factor``× that level (``"↑ N"``) or below 1/``factor`` of it
    (``"↓ N"``); ``"–"``: never."""
    y = np.abs(y)
    ok = np.isfinite(y)
    x, y = x[ok], y[ok]
    ref = y[x >= after]
    if ref.size == 0 or ref[0] == 0:
        return "–"
    for i in np.flatnonzero(x >= after):
        if (y[i:] >= factor * ref[0]).all():
            return f"↑ {x[i]:.0f}"
        if (y[i:] <= ref[0] / factor).all():
            return f"↓ {x[i]:.0f}"
    return "–"


def arm_order(runs: dict[str, Any]) -> list[str]:
    """The diagnosed arms in :data:`DIAGNOSIS_COLORS`' order (SRCP first), others after."""
    return [m for m in DIAGNOSIS_COLORS if m in runs] + sorted(set(runs) - set(DIAGNOSIS_COLORS))


def onset_table(runs: dict[str, dict[str, Any]]) -> list[str]:
    methods = arm_order(runs)
    lines = ["| quantity | " + " | ".join(f"{m}: leaves its step-100 level | {m}: start → end"
                                         for m in methods) + " |",
             "|" + " --- |" * (2 * len(methods) + 1)]
    for key in ONSET:
        cells = []
        for m in methods:
            x, y = _series(runs[m], key)
            ok = np.isfinite(y)
            if not ok.any():
                cells += ["–", "–"]
                continue
            first = y[ok][1] if ok.sum() > 1 else y[ok][0]  # past step 1's drift NaN
            cells += [onset(x, y), f"{first:.3g} → {y[ok][-1]:.3g}"]
        lines.append(f"| `{key}` | " + " | ".join(cells) + " |")
    return lines


def _curve(run: dict[str, list[float]], key: str) -> np.ndarray:
    """One of a unit's logged curves, or a derived one: ``phi_relative`` = √(φ loss) / |V|,
    ``sf_relative`` = √(ψ loss) / |Q| (a TD loss grows with the square of what it fits); NaN
    where the unit did not log it."""
    def get(name: str) -> np.ndarray:
        return np.asarray(run.get(name, [np.nan] * len(run["step"])), float)

    with np.errstate(divide="ignore", invalid="ignore"):
        if key == "phi_relative":
            return np.sqrt(get("phi_loss")) / np.abs(get("phi_value"))
        if key == "sf_relative":
            return np.sqrt(get("sf_loss")) / np.abs(get("q"))
    return np.abs(get(key)) if key in ("phi_value", "q") else get(key)


SCREEN_PANELS = (("phi_loss", "φ loss (HILP value TD)"), ("phi_value", "|V|, HILP's mean value"),
                 ("phi_relative", "√(φ loss) / |V|"), ("sf_loss", "ψ loss (SF TD)"),
                 ("q", "|Q| = |ψ·z|, the actor's mean Q"), ("sf_relative", "√(ψ loss) / |Q|"))


def plot_screen(units: list[dict[str, Any]], path: Path) -> Path | None:
    """φ's and ψ's training losses of each variant beside the scales they fit (V and Q) and
    the losses relative to them: each seed thin, the seeds' mean thick."""
    curves = [u for u in units if "loss_curve" in u]
    if not curves:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from srcp_gym.atomic import save_figure

    fig, axes = plt.subplots(2, 3, figsize=(13, 6.4))
    variants = [v for v in VARIANTS if any(u["variant"] == v for u in curves)]
    colors = dict(zip(variants, plt.get_cmap("tab10").colors, strict=False))
    for ax, (key, title) in zip(axes.flat, SCREEN_PANELS, strict=True):
        for v in variants:
            runs = [u["loss_curve"] for u in curves if u["variant"] == v]
            n = min(len(r["step"]) for r in runs)
            ys = [_curve(r, key)[:n] for r in runs]
            for r, y in zip(runs, ys, strict=True):
                ax.plot(r["step"][:n], y, color=colors[v], lw=0.6, alpha=0.35)
            with warnings.catch_warnings():  # a step no seed logged stays NaN: a gap
                warnings.simplefilter("ignore", RuntimeWarning)
                mean = np.nanmean(ys, axis=0)
            ax.plot(runs[0]["step"][:n], mean,
                    color=colors[v], lw=1.8, label=f"{v} ({len(runs)} seed"
                    f"{'s' * (len(runs) > 1)})")
        ax.set_yscale("log")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("gradient step", fontsize=8)
        ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=8)
    fig.suptitle(f"The variants' screen, walker states, {curves[0]['steps']} steps: training "
                 "losses, the scales they fit, and the losses relative to them (thin: each "
                 "seed; thick: their mean)", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path, dpi=80)  # closes it
    return path


def plot_diagnosis(obs: str, runs: dict[str, dict[str, Any]], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from srcp_gym.atomic import save_figure
    from srcp_sb3.srcp.components.basic_features import FeaturesConfig

    fig, axes = plt.subplots(2, 6, figsize=(20, 6.4))
    order = arm_order(runs)
    for ax, (key, title) in zip(axes.flat, PANELS, strict=True):
        for m in order:
            x, y = _series(runs[m], key)
            ax.plot(x, -y if key == "value" else y, color=DIAGNOSIS_COLORS.get(m, "tab:gray"),
                    lw=1.0, label=m)
        if key == "value":  # V = −Σ γ_h^t: no discounted distance is farther than this
            ax.axhline(1 / (1 - FeaturesConfig.hilp_discount), color="grey", ls="--", lw=0.8)
        v = np.concatenate([np.abs(_series(u, key)[1]) for u in runs.values()])
        v = v[np.isfinite(v) & (v > 0)]
        if v.size and v.max() / v.min() > 30:
            ax.set_yscale("log")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("gradient step", fontsize=8)
        ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=8)
    u = next(iter(runs.values()))
    fig.suptitle(f"{', '.join(order)}: walker {obs}, seed {u['seed']}, {u['steps']} steps at "
                 f"batch {u['batch_size']}: losses and diagnostics on a fixed probe batch",
                 fontsize=10)
    fig.tight_layout()
    save_figure(fig, path, dpi=80)  # closes it
    return path


def units(unit_class: Any) -> list[Any]:
    """The stability units, in the campaign's order: the states diagnosis, the screen (seed
    by seed), the pixel diagnosis, random actions, the confirmation."""
    def diag(obs: str) -> list[Any]:
        arms = ("srcp", "srcp_no_se", *(PIXEL_DIAGNOSED_VARIANTS if obs == "pixels" else ()))
        return [unit_class("stability", f"diagnose_{obs}_{m}_s0", f"stability/diagnose_{obs}",
                           {"states": 1200, "pixels": 1500}[obs], diagnose(obs, m))
                for m in arms]

    def screens(seeds: tuple[int, ...]) -> list[Any]:
        return [unit_class("stability", f"screen_{v}_s{s}", "stability/screen", 900,
                           screen(v, s)) for s in seeds for v in VARIANTS]

    def confirmation(arm: str, seed: int, budget: int) -> Any:
        # A screen run of the same arm and seed at the first budget is evaluated, not trained.
        copied = arm in VARIANTS and seed in SCREEN_SEEDS and budget == SCREEN_STEPS
        kind = f"stability/confirm_{budget}" + ("_from_screen" if copied else "")
        estimate = 90 if copied else {3000: 700, 8000: 1100}[budget]
        return unit_class("stability", f"confirm_{arm}_s{seed}_{budget}", kind, estimate,
                          confirm(arm, seed, budget))

    arms = confirm_arms() or []  # listed once the screen is complete
    confirms = [confirmation(a, s, b) for b in CONFIRM_BUDGETS for s in CONFIRM_SEEDS
                for a in arms]
    randoms = [unit_class("stability", f"random_s{s}", "stability/random", 60,
                          random_actions(s)) for s in CONFIRM_SEEDS]
    return [*diag("states"), *screens(SCREEN_SEEDS), *diag("pixels"), *randoms, *confirms]


def main(argv: list[str] | None = None) -> None:
    from campaign import WORK

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--refresh-curves", action="store_true",
                   help="re-read committed screen units' curves from their run folders")
    p.add_argument("--work", type=Path, default=WORK, help="the campaign's work folder")
    args = p.parse_args(argv)
    if not args.refresh_curves:
        p.error("nothing to do: the units run through benchmarks/campaign.py; "
                "--refresh-curves re-reads the screen's curves")
    for name in refresh_curves(args.work):
        print(f"re-read: stability/{name}")


if __name__ == "__main__":
    main()
