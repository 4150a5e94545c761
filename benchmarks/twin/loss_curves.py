"""Loss curves of our SRCP and the authors' SRCP trained on the same pixel batches.

Issue 24, part 3: does the authors' SRCP show the rise of φ's and ψ's losses that ours
shows on walker pixels (φ 0.28 → 39, ψ 0.5 → 59 within 1000 steps at batch 64, heads 256)?

1. **Data.** Walker RND exploration data, collected and rendered at 64×64 (``fast`` look)
   by ``zero_shot_pixels.prepare_data`` (URLB's small sizes), under ``--data``.
2. **Twins.** Both agents at the same sizes: the authors' encoder (4 conv layers of 32
   filters, the 512-d trunk), every hidden width ``--width``, embeddings ``--width // 2``,
   z 50, batch ``--batch-size``, fp32, one torch thread each. Ours starts from the authors'
   initial weights (equivalence.py's state-dict map). Each step, one batch of our sampler
   (``OfflineDataset.sample``, a numpy Generator seeded with the seed) goes to both: to the
   authors' ``agent.update`` in a persistent worker (their python; ``twin_client.py``) and to
   our ``SRCP.train_step``, at the same time (two processes). The random draws inside the
   updates are each side's own, seeded with the seed.
3. **Logs.** Every step's losses of both sides go to ``ours.csv`` and ``theirs.csv``
   (columns: :data:`COLUMNS`, their names on each side in :data:`OUR_NAMES` and
   :data:`THEIR_NAMES`); ``loss_curves.png`` overlays them, one panel per loss.

Resumable: both sides are checkpointed every ``--checkpoint-every`` steps (ours: the SB3
model file; theirs: ``torch.save`` of their networks, optimisers and RNG states; the
sampler's state) and a rerun continues from the last checkpoint.

    python benchmarks/twin/loss_curves.py                     # seed 0, 1000 steps
    python benchmarks/twin/loss_curves.py --seeds 0 1 2
    python benchmarks/twin/loss_curves.py --plot-only --seeds 0 1 2
    python benchmarks/twin/loss_curves.py --smoke --out /tmp/lc   # tiny sizes, minutes
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import re
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

#: The canonical loss columns of both CSVs.
COLUMNS = ("phi_loss", "sf_loss", "icm_loss", "actor_loss", "q", "bc_loss", "bc_uncond_loss",
           "phi_advantage")
#: Canonical column -> our ``train_step`` log name.
OUR_NAMES = {"phi_loss": "phi_loss", "sf_loss": "sf_loss", "icm_loss": "rep_loss",
             "actor_loss": "actor_loss", "q": "q", "bc_loss": "bc_loss",
             "bc_uncond_loss": "bc_uncond_loss", "phi_advantage": "phi_advantage"}
#: Canonical column -> the authors' metric name (``srcp.py``'s metrics dict; ``q`` and
#: ``bc_uncond_loss`` are recorded by the worker: their actor's min(F1·z, F2·z) mean and
#: the second ``consistency_losses`` call, which their metrics do not log).
THEIR_NAMES = {"phi_loss": "phi_loss", "sf_loss": "sf_loss", "icm_loss": "icm_loss",
               "actor_loss": "actor_loss", "q": "q", "bc_loss": "bc_loss",
               "bc_uncond_loss": "bc_uncond_loss", "phi_advantage": "hilp/adv_mean"}
#: The figure's panels: title -> columns (the consistency panel shows both branches).
PANELS = {"φ loss (HILP value)": ("phi_loss",), "ψ loss (SF TD)": ("sf_loss",),
          "ICM loss (encoder)": ("icm_loss",), "actor loss": ("actor_loss",),
          "Q (actor)": ("q",), "consistency loss (cond, uncond --)": ("bc_loss",
                                                                     "bc_uncond_loss")}
DOMAIN = "walker"
SMOKE = dict(transitions=2000, steps=6, checkpoint_every=3, width=16, batch_size=8)


def sizes(width: int, batch_size: int) -> Any:
    """The harness's Sizes at the benchmark's widths (zero_shot_pixels.head_sizes)."""
    from equivalence import Sizes

    return Sizes(hidden_dim=width, feature_dim=width // 2, phi_hidden_dim=width,
                 backward_hidden_dim=width, z_dim=50, batch_size=batch_size)


def our_policy_kwargs(width: int) -> dict[str, int]:
    from zero_shot_pixels import head_sizes

    kwargs = head_sizes(width)
    kwargs["t_dim"] = 50  # cm1.py's time embedding is z_dim wide
    return kwargs


def load_data(data_root: str, transitions: int) -> Any:
    """Collect (resumable) and render the RND data; the pixel dataset."""
    from zero_shot_pixels import prepare_data

    from srcp_sb3.runs import RunConfig, load_run_dataset

    t = time.perf_counter()
    collected, rendered = prepare_data("rnd", transitions, data_root, "fast")
    print(f"data: collected in {collected:.0f} s, rendered in {rendered:.0f} s "
          f"(this call {time.perf_counter() - t:.0f} s)", flush=True)
    return load_run_dataset(RunConfig(domain=DOMAIN, obs_type="pixels", render_quality="fast",
                                      dataset=str(Path(data_root) / "data" / DOMAIN / "rnd")))


def build_ours(dataset: Any, args: argparse.Namespace, seed: int, precision: str = "fp32",
               authors_timing: bool = False) -> Any:
    from srcp_sb3 import SRCP
    from srcp_sb3.methods import method_kwargs

    return SRCP("CnnPolicy", None, dataset=dataset, batch_size=args.batch_size, seed=seed,
                device="cpu", precision=precision, prefetch=False,
                policy_kwargs=our_policy_kwargs(args.width),
                **{**method_kwargs("srcp"), "phi_targets_in_loss": authors_timing})


def ours_only_tag(args: argparse.Namespace) -> str:
    """The files of an ``--ours-only`` run: its precision, and ``-timing`` with
    ``--authors-timing``."""
    return args.precision + ("-timing" if getattr(args, "authors_timing", False) else "")


def load_their_init(model: Any, theirs: dict[str, np.ndarray], sz: Any) -> None:
    """Their initial weights into ours, through the harness's checked state-dict map."""
    import torch
    from equivalence import check_map, key_map, our_params, to_ours

    init = {k: torch.from_numpy(np.array(v)) for k, v in theirs.items()}
    mapping = key_map(list(init), "srcp")
    ours = our_params(model)
    check_map(mapping, init, ours, sz)
    loaded = {v: to_ours(k, init[k], sz).to(ours[v].dtype) for k, v in mapping.items()
              if v is not None}
    model.policy.load_state_dict({**model.policy.state_dict(), **loaded})


def _row(step: int, logs: dict[str, float], names: dict[str, str], seconds: float) -> dict:
    row: dict[str, Any] = {"step": step}
    for col in COLUMNS:
        row[col] = logs.get(names[col], float("nan"))
    row["seconds"] = seconds
    return row


def read_rows(path: Path, upto: int | None = None) -> list[dict[str, float]]:
    if not path.exists():
        return []
    with open(path, newline="") as f:
        rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]
    return [r for r in rows if upto is None or r["step"] <= upto]


def write_rows(path: Path, rows: list[dict[str, Any]], columns: Any = COLUMNS) -> None:
    """The loss log, atomically: ``step``, ``columns``, ``seconds``."""
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["step", *columns, "seconds"])
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


def run_seed(args: argparse.Namespace, dataset: Any, seed: int, out: Path) -> dict[str, Any]:
    """Train both twins for ``args.steps`` steps (resumable); returns the summary record."""
    import torch
    from twin_client import AuthorsAgent

    from srcp_gym.atomic import write_json_atomic
    from srcp_sb3 import SRCP
    from srcp_sb3.common.hardware import machine

    torch.set_num_threads(1)
    folder = out / f"s{seed}"
    ckpt = folder / "checkpoints"
    ckpt.mkdir(parents=True, exist_ok=True)
    done_file = folder / "result.json"
    if done_file.exists() and json.loads(done_file.read_text())["steps"] >= args.steps:
        return json.loads(done_file.read_text())
    sz = sizes(args.width, args.batch_size)
    their_sizes = {k: v for k, v in vars(sz).items() if k != "batch_size"}
    state_file = folder / "progress.json"
    start = json.loads(state_file.read_text())["step"] if state_file.exists() else 0
    with AuthorsAgent(threads=1) as theirs:
        init = theirs.init("srcp", "pixels", dataset.observation_shape, their_sizes,
                           args.batch_size, seed)
        rng = np.random.default_rng(seed)
        if start:
            model = SRCP.load(ckpt / f"ours_{start}.zip", dataset=dataset, device="cpu")
            theirs.load(str(ckpt / f"theirs_{start}.pt"))
            rng.bit_generator.state = json.loads(state_file.read_text())["sampler"]
            print(f"seed {seed}: resumed at step {start}", flush=True)
        else:
            model = build_ours(dataset, args, seed)
            load_their_init(model, init, sz)
        model.policy.set_training_mode(True)
        ours_rows = read_rows(folder / "ours.csv", start)
        their_rows = read_rows(folder / "theirs.csv", start)
        sample_kwargs = sampler_options(model)
        t0 = time.perf_counter()
        for step in range(start + 1, args.steps + 1):
            batch = dataset.sample(args.batch_size, rng, **sample_kwargs)
            from twin_client import lockstep_update

            logs, metrics, t_ours, t_both = lockstep_update(theirs, model, batch, step)
            ours_rows.append(_row(step, logs, OUR_NAMES, t_ours))
            their_rows.append(_row(step, metrics, THEIR_NAMES, t_both))
            if step % args.checkpoint_every == 0 or step == args.steps:
                model._n_updates = step
                model.num_timesteps = step
                model.save(ckpt / f"ours_{step}.zip")
                theirs.save(str(ckpt / f"theirs_{step}.pt"))
                write_rows(folder / "ours.csv", ours_rows)
                write_rows(folder / "theirs.csv", their_rows)
                write_json_atomic(state_file, {"step": step, "sampler": rng.bit_generator.state})
                for old in ckpt.iterdir():  # keep the last checkpoint only
                    m = re.fullmatch(r"(ours|theirs)_(\d+)\.(zip|pt)", old.name)
                    if m and int(m.group(2)) < step:
                        old.unlink()
                r_o, r_t = ours_rows[-1], their_rows[-1]
                print(f"seed {seed} step {step}: φ ours {r_o['phi_loss']:.3g} theirs "
                      f"{r_t['phi_loss']:.3g} | ψ ours {r_o['sf_loss']:.3g} theirs "
                      f"{r_t['sf_loss']:.3g} | {(time.perf_counter() - t0) / (step - start):.2f}"
                      " s/step", flush=True)
        result = {"seed": seed, "steps": args.steps, "batch_size": args.batch_size,
                  "width": args.width, "transitions": args.transitions,
                  "at": {str(s): {"ours": _pick(ours_rows, s), "theirs": _pick(their_rows, s)}
                         for s in checkpoints_of(args.steps)},
                  "authors_versions": theirs.versions, "machine": machine()}
    write_json_atomic(done_file, result)
    return result


def evaluate_seed(args: argparse.Namespace, dataset: Any, seed: int, out: Path,
                  n_episodes: int = 5, n_inference: int = 10_000,
                  ours_only: str | None = None) -> dict[str, Any]:
    """Both sides of a finished twin run, zero-shot on the four walker tasks with our
    protocol (as ``train.py`` does on states): ours as it is, theirs through their own
    ``act`` and skill inference. With ``ours_only`` (an :func:`ours_only_tag`): only ours of
    that ``--ours-only`` run. Each result file is kept, so this resumes."""
    import torch
    from train import AuthorsPolicy, evaluate
    from twin_client import AuthorsAgent

    from srcp_sb3 import SRCP

    torch.set_num_threads(1)
    folder, step = out / f"s{seed}", args.steps
    ckpt = folder / "checkpoints"
    data = Path(args.data) / "data" / DOMAIN / "rnd"
    eval_args = argparse.Namespace(max_episode_steps=None, eval_episodes=n_episodes,
                                   inference_transitions=n_inference)
    tag = f"-{ours_only}" if ours_only else ""
    model = SRCP.load(ckpt / f"ours{tag}_{step}.zip", dataset=dataset, device="cpu")
    model.policy.set_training_mode(False)
    ours = evaluate(model, dataset, eval_args, data, seed, f"srcp (ours{tag})",
                    folder / f"eval_ours{tag}.json", obs_type="pixels")
    record = {"ours": {k: float(np.mean(v)) for k, v in ours.returns.items()},
              "episodes": {"ours": ours.returns}, "eval_episodes": n_episodes,
              "inference_transitions": n_inference,
              "precision": (ours_only or "fp32").split("-")[0],
              "authors_timing": bool(ours_only and ours_only.endswith("-timing"))}
    if tag:
        return record
    with AuthorsAgent(threads=1) as client:
        sz = sizes(args.width, args.batch_size)
        client.init("srcp", "pixels", dataset.observation_shape,
                    {k: v for k, v in vars(sz).items() if k != "batch_size"},
                    args.batch_size, seed)
        client.load(str(ckpt / f"theirs_{step}.pt"))
        theirs = evaluate(AuthorsPolicy(client, "srcp"), dataset, eval_args, data, seed,
                          "srcp (authors)", folder / "eval_theirs.json", obs_type="pixels")
    record["theirs"] = {k: float(np.mean(v)) for k, v in theirs.returns.items()}
    record["episodes"]["theirs"] = theirs.returns
    return record


def sampler_options(model: Any) -> dict[str, Any]:
    """What our model's batches are drawn with (the goal and future-state options)."""
    return dict(p_randomgoal=model.p_randomgoal, future_discount=model.future_discount,
                **model.policy.objective.sample_options)


def ours_from_their_init(dataset: Any, args: argparse.Namespace, seed: int,
                         precision: str) -> Any:
    """Ours at ``precision`` with the authors' initial weights (built by their worker)."""
    from twin_client import AuthorsAgent

    sz = sizes(args.width, args.batch_size)
    with AuthorsAgent(threads=1) as theirs:
        init = theirs.init("srcp", "pixels", dataset.observation_shape,
                           {k: v for k, v in vars(sz).items() if k != "batch_size"},
                           args.batch_size, seed)
    model = build_ours(dataset, args, seed, precision=precision,
                       authors_timing=getattr(args, "authors_timing", False))
    load_their_init(model, init, sz)
    return model


def first_update_losses(args: argparse.Namespace, dataset: Any, seed: int) -> dict[str, float]:
    """Ours in fp32 on the seed's first batch, from the authors' initial weights: the
    losses its first row logs. Equal (to float32 rounding) to an earlier run's first row only
    if that run's data, first batch and initial weights were the same, so an ours-only run on
    another machine can show it trains on the twin run's batches."""
    import torch

    torch.set_num_threads(1)
    model = ours_from_their_init(dataset, args, seed, "fp32")
    model.policy.set_training_mode(True)
    batch = dataset.sample(args.batch_size, np.random.default_rng(seed),
                           **sampler_options(model))
    return {c: v for c, v in _row(1, model.train_step(model._batch_to_tensors(batch)),
                                  OUR_NAMES, 0.0).items() if c in COLUMNS}


def run_ours_only(args: argparse.Namespace, dataset: Any, seed: int, out: Path) -> None:
    """Ours alone at ``--precision`` (e.g. bf16, as zero_shot_pixels.py trains), or with
    ``--authors-timing`` the authors' target timing (``phi_targets_in_loss=True``), on the
    twin run's batches (the same sampler seed) from the same initial weights (their init,
    built by the worker, then closed): ``ours_<tag>.csv``. Resumable like the twins."""
    import torch

    from srcp_gym.atomic import write_json_atomic
    from srcp_sb3 import SRCP

    torch.set_num_threads(1)
    tag = ours_only_tag(args)
    folder = out / f"s{seed}"
    ckpt = folder / "checkpoints"
    ckpt.mkdir(parents=True, exist_ok=True)
    state_file = folder / f"progress_{tag}.json"
    start = json.loads(state_file.read_text())["step"] if state_file.exists() else 0
    if start >= args.steps:
        return
    rng = np.random.default_rng(seed)
    if start:
        model = SRCP.load(ckpt / f"ours-{tag}_{start}.zip", dataset=dataset, device="cpu")
        rng.bit_generator.state = json.loads(state_file.read_text())["sampler"]
    else:
        model = ours_from_their_init(dataset, args, seed, args.precision)
    model.policy.set_training_mode(True)
    csv_path = folder / f"ours_{tag}.csv"
    rows = read_rows(csv_path, start)
    kwargs = sampler_options(model)
    t0 = time.perf_counter()
    for step in range(start + 1, args.steps + 1):
        batch = dataset.sample(args.batch_size, rng, **kwargs)
        t = time.perf_counter()
        logs = model.train_step(model._batch_to_tensors(batch))
        rows.append(_row(step, logs, OUR_NAMES, time.perf_counter() - t))
        if step % args.checkpoint_every == 0 or step == args.steps:
            model._n_updates = model.num_timesteps = step
            model.save(ckpt / f"ours-{tag}_{step}.zip")
            write_rows(csv_path, rows)
            write_json_atomic(state_file, {"step": step, "sampler": rng.bit_generator.state})
            for old in ckpt.glob(f"ours-{tag}_*.zip"):
                if int(old.stem.split("_")[1]) < step:
                    old.unlink()
            print(f"seed {seed} ours {tag} step {step}: φ {rows[-1]['phi_loss']:.3g} ψ "
                  f"{rows[-1]['sf_loss']:.3g} | {(time.perf_counter() - t0) / (step - start):.2f}"
                  " s/step", flush=True)


def checkpoints_of(steps: int) -> list[int]:
    return sorted({1, *[s for s in (250, 500, 1000) if s <= steps], steps})


def _pick(rows: list[dict[str, float]], step: int) -> dict[str, float]:
    row = next(r for r in rows if int(r["step"]) == step)
    return {c: row[c] for c in COLUMNS}


def smooth(y: np.ndarray, k: int) -> np.ndarray:
    """Centred running mean over ``k`` steps (NaNs ignored)."""
    if k <= 1 or len(y) < k:
        return y
    pad = np.pad(y, (k // 2, k - 1 - k // 2), mode="edge")
    ok = np.isfinite(pad)
    num = np.convolve(np.where(ok, pad, 0.0), np.ones(k), "valid")
    den = np.convolve(ok.astype(float), np.ones(k), "valid")
    return num / np.maximum(den, 1)


def plot(out: Path, seeds: list[int], title: str) -> Path | None:
    """``loss_curves.png``: one panel per loss, ours (blue) and theirs (orange) per seed,
    thin raw and a 25-step running mean; log y where a panel is positive and spans decades."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = {s: (read_rows(out / f"s{s}" / "ours.csv"), read_rows(out / f"s{s}" / "theirs.csv"))
            for s in seeds}
    runs = {s: r for s, r in runs.items() if r[0] and r[1]}
    extra = {s: read_rows(out / f"s{s}" / "ours_bf16.csv") for s in seeds}
    extra = {s: r for s, r in extra.items() if r}
    if not runs:
        return None
    fig, axes = plt.subplots(2, 3, figsize=(14, 7.5))
    for ax, (name, cols) in zip(axes.flat, PANELS.items()):
        values = []
        for s, (ours, theirs) in runs.items():
            for rows, color, who in ((ours, "tab:blue", "ours"), (theirs, "tab:orange",
                                                                  "authors")):
                x = np.array([r["step"] for r in rows])
                for col, style in zip(cols, ("-", "--")):
                    y = np.array([r[col] for r in rows])
                    values.append(y[np.isfinite(y)])
                    ax.plot(x, y, color=color, alpha=0.12, lw=0.6, ls=style)
                    label = f"{who}" if s == min(runs) and style == "-" else None
                    ax.plot(x, smooth(y, 25), color=color, lw=1.6, ls=style, label=label)
        for s, rows in extra.items():  # ours in bf16 on the same batches (run_ours_only)
            x = np.array([r["step"] for r in rows])
            for col, style in zip(cols, ("-", "--")):
                y = np.array([r[col] for r in rows])
                values.append(y[np.isfinite(y)])
                ax.plot(x, smooth(y, 25), color="tab:green", lw=1.2, ls=style,
                        label="ours, bf16" if s == min(extra) and style == "-" else None)
        v = np.concatenate(values) if values else np.array([])
        if len(v) and v.min() > 0 and v.max() / v.min() > 30:
            ax.set_yscale("log")
        ax.set_title(name)
        ax.set_xlabel("gradient step")
        ax.set_ylabel("Q value" if name.startswith("Q") else "loss")
        ax.grid(alpha=0.3)
    axes.flat[0].legend()
    steps = max(int(r["step"]) for ours, _ in runs.values() for r in ours)
    fig.suptitle(f"{title}\nn = {len(runs)} seed(s), {steps} gradient steps; thin: raw, "
                 "thick: 25-step running mean", fontsize=10)
    fig.tight_layout()
    path = out / "loss_curves.png"
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def table(out: Path, seeds: list[int], steps: int) -> str:
    """Markdown: φ and ψ (and the rest) of both sides at steps 1, 250, 500, 1000 (mean of a
    ±10-step window, so one noisy batch does not decide a row), per seed."""
    lines = ["| seed | step | side | " + " | ".join(COLUMNS) + " |",
             "|" + " --- |" * (len(COLUMNS) + 3)]
    for s in seeds:
        rows = {side: read_rows(out / f"s{s}" / f"{side}.csv") for side in ("ours", "theirs")}
        for step in checkpoints_of(steps):
            for side, rs in rows.items():
                window = [r for r in rs if abs(r["step"] - step) <= 10]
                if not any(int(r["step"]) == step for r in rs):
                    continue
                vals = [np.nanmean([r[c] for r in window]) for c in COLUMNS]
                lines.append(f"| {s} | {step} | {side} | " + " | ".join(f"{v:.3g}" for v in vals)
                             + " |")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", nargs="+", type=int, default=[0])
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--transitions", type=int, default=30_000)
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--width", type=int, default=256)
    p.add_argument("--checkpoint-every", type=int, default=250)
    p.add_argument("--data", default="bench_runs/twin", help="data root (data/walker/rnd)")
    p.add_argument("--out", default="bench_runs/twin/loss_curves")
    p.add_argument("--plot-only", action="store_true")
    p.add_argument("--ours-only", action="store_true",
                   help="train only ours, at --precision, on the twin run's batches")
    p.add_argument("--precision", default="bf16", choices=["fp32", "bf16"],
                   help="with --ours-only: our precision (zero_shot_pixels.py trains in bf16)")
    p.add_argument("--authors-timing", action="store_true",
                   help="with --ours-only: the authors' target timing (phi_targets_in_loss)")
    p.add_argument("--smoke", action="store_true", help="tiny sizes: checks the pipeline")
    return p


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    if args.smoke:
        for k, v in SMOKE.items():
            setattr(args, k, v)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if not args.plot_only:
        dataset = load_data(args.data, args.transitions)
        for seed in args.seeds:
            (run_ours_only if args.ours_only else run_seed)(args, dataset, seed, out)
    from srcp_sb3.common.hardware import machine_line

    title = (f"SRCP, walker pixels, RND data ({args.transitions} transitions): ours vs the "
             f"authors' on the same batches; batch {args.batch_size}, heads {args.width}, "
             f"fp32; seeds {args.seeds}\n{machine_line()}")
    path = plot(out, args.seeds, title)
    print(table(out, args.seeds, args.steps))
    if path:
        print(f"figure: {path}")


if __name__ == "__main__":
    main()
