"""Twin training runs on walker states: ours and the authors' SRCP, HILP and FB on the same
batches, evaluated with our zero-shot protocol.

Issue 24, part 2.

1. **Data.** ``--episodes`` walker episodes of the random-skill agent (states, 24-d), the
   data of ``benchmarks/zero_shot_small.py``, under ``--out``.
2. **Twins.** Per method and seed, both agents at the same sizes (hidden 256, embeddings
   128, z 50, batch ``--batch-size``, fp32, 1 thread each) and the authors' architecture on
   states: no encoder (``encoder_identity`` on ours). Ours starts from the authors' initial
   weights (equivalence.py's map). Each step one batch of our sampler (a numpy Generator
   seeded with the seed) goes to the authors' ``agent.update`` (a persistent worker, their
   python) and to our ``train_step`` at the same time. Each side's random draws are its own.
3. **Evaluation.** Our protocol (``srcp_sb3.evaluation.evaluate_zero_shot``: z from
   ``--inference-transitions`` labelled transitions, ``--eval-episodes`` episodes per task)
   for both: ours as it is, theirs through :class:`AuthorsPolicy`, their own ``act``
   (eval mode) and their own ``infer_meta_from_obs_and_rewards``.

Prints per method the table per task and on average (95% bootstrap CIs over seeds) and
P(ours > theirs). Each run folder ``runs/<method>_s<seed>`` holds both sides' checkpoints
(every ``--checkpoint-every`` steps; a rerun continues from the last), the loss CSVs, both
evaluations and ``result.json`` (with the machine record). ``loss_<method>.png`` overlays
both sides' losses.

    python benchmarks/twin/train.py                       # 3 methods × 5 seeds, 3000 steps
    python benchmarks/twin/train.py --methods hilp --seeds 0 1
    python benchmarks/twin/train.py --report-only
    python benchmarks/twin/train.py --smoke --out /tmp/twin_train   # tiny sizes, minutes
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from contextlib import nullcontext
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from loss_curves import read_rows, smooth, write_rows  # noqa: E402

DOMAIN = "walker"
#: Our log name -> the authors' metric name, per method (equivalence.LOSS_NAMES, plus Q;
#: their ``q`` and ``bc_uncond_loss`` for SRCP are recorded by the worker).
NAMES: dict[str, dict[str, str]] = {
    "srcp": {"rep_loss": "icm_loss", "sf_loss": "sf_loss", "phi_loss": "phi_loss",
             "actor_loss": "actor_loss", "q": "q", "bc_loss": "bc_loss",
             "bc_uncond_loss": "bc_uncond_loss"},
    "hilp": {"sf_loss": "sf_loss", "phi_loss": "phi_loss", "actor_loss": "actor_loss",
             "q": "q"},
    "fb": {"fb_loss": "fb_diag+fb_offdiag", "ortho_loss": "orth_loss", "q": "q",
           "actor_loss": "actor_loss"},
}
#: The panels' names, as the docs write them (the columns keep the logged keys).
LABELS = {"rep_loss": "ICM loss (encoder)", "sf_loss": "ψ loss (SF TD)",
          "phi_loss": "φ loss (HILP value)", "actor_loss": "actor loss", "q": "Q (actor)",
          "bc_loss": "consistency loss (cond)", "bc_uncond_loss": "consistency loss (uncond)",
          "fb_loss": "FB loss", "ortho_loss": "orthonormality loss"}
SMOKE = dict(episodes=3, max_episode_steps=100, steps=6, checkpoint_every=3, batch_size=8,
             width=16, eval_episodes=1, inference_transitions=100, seeds=[0])


class AuthorsPolicy:
    """The authors' agent behind our evaluation interface (``infer_skill``, ``set_skill``,
    ``predict``): their ``act`` in eval mode and their reward-based skill inference."""

    def __init__(self, client: Any, method: str) -> None:
        self.client, self.method = client, f"{method} (authors)"
        # Their eval mode: the DDPG mean (HILP, FB), the consistency sampler (SRCP).
        self.eval_deterministic = method != "srcp"
        self.z: np.ndarray | None = None

    def infer_skill(self, rewards: np.ndarray, obs: np.ndarray) -> np.ndarray:
        # Our protocol labels each transition's reward at its next observation and passes
        # that as ``obs``; their function reads ``obs`` (srcp.py / sf.py feature_type
        # 'state', fb_ddpg.py's B(obs)), so it gets the same observations.
        return np.asarray(self.client.infer(obs, np.asarray(rewards, np.float32), obs))

    def set_skill(self, z: np.ndarray, n_envs: int | None = None) -> AuthorsPolicy:
        self.z = np.asarray(z, np.float32)
        return self

    def predict(self, obs: np.ndarray, deterministic: bool = False) -> tuple[np.ndarray, None]:
        if self.z is None:
            raise RuntimeError("set_skill first")
        if self.z.ndim == 2:  # one skill per env
            actions = [self.client.act(o[None], z) for o, z in zip(obs, self.z, strict=True)]
            return np.concatenate(actions), None
        return self.client.act(np.asarray(obs, np.float32), self.z), None


def sizes(width: int, batch_size: int) -> Any:
    from equivalence import Sizes

    return Sizes(hidden_dim=width, feature_dim=width // 2, phi_hidden_dim=width,
                 backward_hidden_dim=width, z_dim=50, batch_size=batch_size)


def build_ours(method: str, dataset: Any, args: argparse.Namespace, seed: int) -> Any:
    from zero_shot_small import RECORDED_SETTINGS

    from srcp_sb3 import SRCP
    from srcp_sb3.methods import method_kwargs

    w = args.width
    kwargs = dict(encoder_identity=True, icm_hidden_dim=w, sf_hidden_dim=w, sf_embed_dim=w // 2,
                  phi_hidden_dim=w, backward_hidden_dim=w, actor_hidden_dim=w,
                  actor_embed_dim=w // 2, t_dim=50)
    return SRCP("MlpPolicy", None, dataset=dataset, batch_size=args.batch_size, seed=seed,
                device="cpu", precision="fp32", prefetch=False, policy_kwargs=kwargs,
                **method_kwargs(method), **RECORDED_SETTINGS)


def load_their_init(model: Any, method: str, init: dict[str, np.ndarray], sz: Any) -> None:
    import torch
    from equivalence import check_map, key_map, our_params, to_ours

    theirs = {k: torch.from_numpy(np.array(v)) for k, v in init.items()}
    mapping = key_map(list(theirs), method)
    ours = our_params(model)
    check_map(mapping, theirs, ours, sz)
    loaded = {v: to_ours(k, theirs[k], sz).to(ours[v].dtype) for k, v in mapping.items()
              if v is not None}
    model.policy.load_state_dict({**model.policy.state_dict(), **loaded})


def their_value(metrics: dict[str, float], name: str) -> float:
    if name == "fb_diag+fb_offdiag":
        return metrics["fb_diag"] + metrics["fb_offdiag"]
    return metrics.get(name, float("nan"))


def env_factory(args: argparse.Namespace, data: Path, obs_type: str = "states") -> Any:
    from srcp_sb3.runs import RunConfig, _EnvFactory

    # Pixels: the look the twins' data was rendered with.
    cfg = RunConfig(domain=DOMAIN, dataset=str(data), obs_type=obs_type, render_quality="fast")
    return _EnvFactory(cfg, args.max_episode_steps)


def evaluate(policy: Any, dataset: Any, args: argparse.Namespace, data: Path, seed: int,
             method: str, path: Path, obs_type: str = "states") -> Any:
    """Our zero-shot protocol on the four walker tasks (the result file, if it exists)."""
    from srcp_sb3.evaluation import ZeroShotResult, evaluate_zero_shot

    if path.exists():
        return ZeroShotResult.load(path)
    import srcp_gym

    result = evaluate_zero_shot(policy, dataset, env_factory(args, data, obs_type),
                                list(srcp_gym.DOMAINS[DOMAIN].tasks), method=method,
                                dataset_name=data.name, seed=seed,
                                n_episodes=args.eval_episodes,
                                n_inference=args.inference_transitions, progress_bar=False)
    result.save(path)
    return result


def run_cell(args: argparse.Namespace, dataset: Any, data: Path, method: str, seed: int,
             out: Path, stream_seed: int | None = None,
             authors_timing: bool = False) -> dict[str, Any]:
    """Train both twins (resumable), evaluate both; the cell's record.

    Control cells train ours alone on the same batches from the same initial weights:
    with ``stream_seed``, its own random draws seeded with ``stream_seed`` instead of
    ``seed`` (what another random stream alone makes); with ``authors_timing``, the same
    draws but the feature learners' targets moved as the authors' code moves them
    (equivalence.authors_behaviour; docs/fidelity.md), to measure that deviation alone."""
    import torch
    from equivalence import authors_behaviour
    from twin_client import AuthorsAgent, lockstep_update

    from srcp_gym.atomic import write_json_atomic
    from srcp_sb3 import SRCP
    from srcp_sb3.common.hardware import machine

    torch.set_num_threads(1)
    control = stream_seed is not None or authors_timing
    stream = seed if stream_seed is None else stream_seed
    folder = out / "runs" / (f"{method}_s{seed}"
                             + (f"_stream{stream_seed}" if stream_seed is not None else "")
                             + ("_authors_timing" if authors_timing else ""))
    done_file = folder / "result.json"
    if done_file.exists():
        return json.loads(done_file.read_text())
    ckpt = folder / "checkpoints"
    ckpt.mkdir(parents=True, exist_ok=True)
    sz = sizes(args.width, args.batch_size)
    their_sizes = {k: v for k, v in vars(sz).items() if k != "batch_size"}
    state_file = folder / "progress.json"
    progress = json.loads(state_file.read_text()) if state_file.exists() else {"step": 0}
    start = progress["step"]
    names = NAMES[method]
    with AuthorsAgent(threads=1) as theirs:
        init = theirs.init(method, "states", dataset.observation_shape, their_sizes,
                           args.batch_size, seed)
        rng = np.random.default_rng(seed)
        if start:
            model = SRCP.load(ckpt / f"ours_{start}.zip", dataset=dataset, device="cpu")
            if not control:
                theirs.load(str(ckpt / f"theirs_{start}.pt"))
            rng.bit_generator.state = progress["sampler"]
        else:
            model = build_ours(method, dataset, args, stream)
            load_their_init(model, method, init, sz)
        model.policy.set_training_mode(True)
        timing = authors_behaviour(model, method) if authors_timing else nullcontext([])
        ours_rows, their_rows = (read_rows(folder / f"{s}.csv", start) for s in ("ours", "theirs"))
        seconds = dict(progress.get("seconds", {"ours": 0.0, "both": 0.0}))
        kwargs = dict(p_randomgoal=model.p_randomgoal, future_discount=model.future_discount,
                      **model.policy.objective.sample_options)
        with timing as switched:
            for step in range(start + 1, args.steps + 1):
                batch = dataset.sample(args.batch_size, rng, **kwargs)
                if control:
                    t = time.perf_counter()
                    logs, metrics = model.train_step(model._batch_to_tensors(batch)), {}
                    t_ours = t_both = time.perf_counter() - t
                else:
                    logs, metrics, t_ours, t_both = lockstep_update(theirs, model, batch, step)
                seconds["ours"] += t_ours
                seconds["both"] += t_both
                ours_rows.append({"step": step, **{k: logs.get(k, float("nan")) for k in names},
                                  "seconds": t_ours})
                if not control:
                    their_rows.append({"step": step, **{k: their_value(metrics, v)
                                                        for k, v in names.items()},
                                       "seconds": t_both})
                if step % args.checkpoint_every == 0 or step == args.steps:
                    model._n_updates = model.num_timesteps = step
                    model.save(ckpt / f"ours_{step}.zip")
                    if not control:
                        theirs.save(str(ckpt / f"theirs_{step}.pt"))
                    write_rows(folder / "ours.csv", ours_rows, list(names))
                    if not control:
                        write_rows(folder / "theirs.csv", their_rows, list(names))
                    write_json_atomic(state_file, {"step": step, "sampler": rng.bit_generator.state,
                                                   "seconds": seconds})
                    for old in ckpt.iterdir():
                        m = re.fullmatch(r"(ours|theirs)_(\d+)\.(zip|pt)", old.name)
                        if m and int(m.group(2)) < step:
                            old.unlink()
                    print(f"{folder.name} step {step}: {seconds['both'] / max(step - 0, 1):.3f} "
                          "s/step (both)", flush=True)
        model.policy.set_training_mode(False)
        ours_eval = evaluate(model, dataset, args, data, seed, f"{method} (ours)",
                             folder / "eval_ours.json")
        their_eval = None if control else evaluate(
            AuthorsPolicy(theirs, method), dataset, args, data, seed, f"{method} (authors)",
            folder / "eval_theirs.json")
        versions = theirs.versions
    record = {"method": method, "seed": seed, "steps": args.steps,
              "batch_size": args.batch_size, "width": args.width,
              "train_seconds": seconds,
              "ours": {k: float(np.mean(v)) for k, v in ours_eval.returns.items()},
              **({"stream_seed": stream, "authors_timing": switched} if control else
                 {"theirs": {k: float(np.mean(v)) for k, v in their_eval.returns.items()}}),
              "eval_episodes": args.eval_episodes,
              "inference_transitions": args.inference_transitions,
              "authors_versions": versions, "machine": machine()}
    write_json_atomic(done_file, record)
    print(f"{folder.name}: ours {np.mean(list(record['ours'].values())):.1f}"
          + ("" if control else
             f", authors {np.mean(list(record['theirs'].values())):.1f}"), flush=True)
    return record


#: A control cell's random stream: the cell's seed + this (same batches, same weights).
STREAM_OFFSET = 100

#: The 2 × 2 of a finished cell: (whose code evaluates, whose trained weights) -> its file.
CROSS = {("ours", "ours"): "eval_ours.json", ("theirs", "theirs"): "eval_theirs.json",
         ("ours", "theirs"): "eval_ours_code_their_weights.json",
         ("theirs", "ours"): "eval_their_code_our_weights.json"}


def their_checkpoint_weights(path: Path) -> dict[str, np.ndarray]:
    """A checkpoint of the worker's (``theirs_<step>.pt``) as ``net.key`` -> array."""
    import torch

    state = torch.load(path, map_location="cpu", weights_only=False)
    return {f"{net}.{k}": v.numpy() for net, sd in state["networks"].items()
            for k, v in sd.items()}


def write_their_checkpoint(model: Any, method: str, template: Path, path: Path,
                           sz: Any) -> None:
    """``template`` (one of their checkpoints) with every mapped tensor replaced by ours:
    their code then acts and infers with our trained weights."""
    import torch
    from equivalence import key_map, our_params, to_theirs

    state = torch.load(template, map_location="cpu", weights_only=False)
    ours = our_params(model)
    for net, sd in state["networks"].items():
        mapping = key_map([f"{net}.{k}" for k in sd], method)
        for k in sd:
            target = mapping[f"{net}.{k}"]
            if target is not None:
                sd[k] = to_theirs(f"{net}.{k}", ours[target], sz).to(sd[k].dtype).clone()
    torch.save(state, path)


def cross_evaluate(args: argparse.Namespace, dataset: Any, data: Path, method: str, seed: int,
                   out: Path) -> dict[str, Any]:
    """Each side's code with the other side's trained weights, evaluated as in ``run_cell``
    (same seed, same settings): separates a gap made by evaluation (skill inference and
    acting) from one made by training. Needs the cell's final checkpoints; resumable."""
    from twin_client import AuthorsAgent

    from srcp_sb3 import SRCP
    from srcp_sb3.evaluation import ZeroShotResult

    folder = out / "runs" / f"{method}_s{seed}"
    ckpt = folder / "checkpoints"
    ours_ckpt, their_ckpt = ckpt / f"ours_{args.steps}.zip", ckpt / f"theirs_{args.steps}.pt"
    if not (folder / "result.json").exists() or not their_ckpt.exists():
        raise FileNotFoundError(f"{folder}: no finished twin cell with step-{args.steps} "
                                "checkpoints; run train.py for it first")
    sz = sizes(args.width, args.batch_size)
    model = SRCP.load(ours_ckpt, dataset=dataset, device="cpu")
    model.policy.set_training_mode(False)
    path = folder / CROSS["theirs", "ours"]
    if not path.exists():
        with AuthorsAgent(threads=1) as theirs:
            their_sizes = {k: v for k, v in vars(sz).items() if k != "batch_size"}
            theirs.init(method, "states", dataset.observation_shape, their_sizes,
                        args.batch_size, seed)
            mixed = ckpt / "theirs_with_our_weights.pt"
            write_their_checkpoint(model, method, their_ckpt, mixed, sz)
            theirs.load(str(mixed))
            evaluate(AuthorsPolicy(theirs, method), dataset, args, data, seed,
                     f"{method} (authors' code, our weights)", path)
            mixed.unlink()
    load_their_init(model, method, their_checkpoint_weights(their_ckpt), sz)
    model.policy.set_training_mode(False)
    evaluate(model, dataset, args, data, seed, f"{method} (our code, authors' weights)",
             folder / CROSS["ours", "theirs"])
    cells = {}
    for (code, weights), name in CROSS.items():
        r = ZeroShotResult.load(folder / name)
        cells[f"{code}_code_{weights}_weights"] = {
            "returns": {k: float(np.mean(v)) for k, v in r.returns.items()},
            "skills": r.meta["skills"]}
    return {"method": method, "seed": seed, "steps": args.steps, "cells": cells,
            "eval_episodes": args.eval_episodes,
            "inference_transitions": args.inference_transitions}


def _our_weights(path: Path) -> dict[str, Any]:
    """A saved model's policy tensors, read without building the model."""
    import io
    import zipfile

    import torch

    with zipfile.ZipFile(path) as z:
        return torch.load(io.BytesIO(z.read("policy.pth")), map_location="cpu",
                          weights_only=False)


def weight_distances(args: argparse.Namespace, method: str, seed: int,
                     out: Path) -> dict[str, dict[str, float]]:
    """Per network of a finished cell, ‖ours − other‖ / ‖ours‖ for each other trained
    network of the same batches and initial weights: the authors', and our control cells
    (another stream, the authors' target timing) where they exist."""
    import torch
    from equivalence import key_map, to_ours

    runs = out / "runs"
    final = f"checkpoints/ours_{args.steps}.zip"
    ours = _our_weights(runs / f"{method}_s{seed}" / final)
    theirs = their_checkpoint_weights(runs / f"{method}_s{seed}" / "checkpoints"
                                      / f"theirs_{args.steps}.pt")
    sz = sizes(args.width, args.batch_size)
    others = {"authors": {v: to_ours(k, torch.from_numpy(np.array(theirs[k])), sz)
                          for k, v in key_map(list(theirs), method).items() if v}}
    for name, folder in (("stream", f"{method}_s{seed}_stream{seed + STREAM_OFFSET}"),
                         ("authors_timing", f"{method}_s{seed}_authors_timing")):
        if (runs / folder / final).exists():
            others[name] = _our_weights(runs / folder / final)
    out_d: dict[str, dict[str, float]] = {}
    for name, other in others.items():
        sums: dict[str, list[float]] = {}
        for k, v in other.items():
            if not (torch.is_tensor(ours[k]) and torch.is_floating_point(ours[k])):
                continue
            net = ".".join(k.split(".")[:2])  # e.g. representation.features
            d = sums.setdefault(net, [0.0, 0.0])
            d[0] += float((ours[k].double() - v.double()).pow(2).sum())
            d[1] += float(ours[k].double().pow(2).sum())
        out_d[name] = {net: float(np.sqrt(a / b)) for net, (a, b) in sorted(sums.items())}
    return out_d


def plot_losses(out: Path, method: str, seeds: list[int]) -> Path | None:
    """``loss_<method>.png``: every loss of ours (blue) and theirs (orange), per seed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [(read_rows(out / "runs" / f"{method}_s{s}" / "ours.csv"),
             read_rows(out / "runs" / f"{method}_s{s}" / "theirs.csv")) for s in seeds]
    runs = [r for r in runs if r[0] and r[1]]
    if not runs:
        return None
    cols = list(NAMES[method])
    fig, axes = plt.subplots(1, len(cols), figsize=(3.6 * len(cols), 3.4))
    for ax, col in zip(np.atleast_1d(axes), cols):
        values = []
        for i, (ours, theirs) in enumerate(runs):
            for rows, color, who in ((ours, "tab:blue", "ours"),
                                     (theirs, "tab:orange", "authors")):
                x = np.array([r["step"] for r in rows])
                y = np.array([r[col] for r in rows])
                values.append(y[np.isfinite(y)])
                ax.plot(x, y, color=color, alpha=0.1, lw=0.5)
                ax.plot(x, smooth(y, 50), color=color, lw=1.4, label=who if i == 0 else None)
        v = np.concatenate(values)
        if len(v) and v.min() > 0 and v.max() / v.min() > 30:
            ax.set_yscale("log")
        label = LABELS.get(col, col)
        theirs = NAMES[method][col]
        ax.set_title(label if theirs == col else f"{label} (theirs: {theirs})", fontsize=9)
        ax.set_xlabel("gradient step")
        ax.set_ylabel("Q value" if col == "q" else "loss")
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].legend()
    steps = max(int(r["step"]) for ours, _ in runs for r in ours)
    fig.suptitle(f"{method}, walker states, random-skill data: ours vs the authors', "
                 f"n = {len(runs)} seed(s), {steps} gradient steps", fontsize=10)
    fig.tight_layout()
    path = out / f"loss_{method}.png"
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def report(out: Path, methods: list[str]) -> str:
    """Markdown: per method, per task mean ± std over seeds for both sides, the average with
    its 95% bootstrap CI, and P(ours > theirs)."""
    from srcp_sb3.common.hardware import machines_summary
    from srcp_sb3.statistics import compare

    parts, machines = [], []
    for method in methods:
        records = [json.loads(p.read_text())
                   for p in sorted((out / "runs").glob(f"{method}_s*/result.json"))]
        if not records:
            continue
        machines += [r.get("machine") for r in records]
        tasks = sorted(records[0]["ours"])
        lines = [f"**{method}**, {len(records)} seed(s) per side "
                 f"(seeds {[r['seed'] for r in records]})", "",
                 "| side | " + " | ".join(tasks) + " | average |",
                 "|" + " --- |" * (len(tasks) + 2)]
        scores = {}
        for side, label in (("ours", f"{method} (ours)"), ("theirs", f"{method} (authors)")):
            s = np.array([[r[side][k] for k in tasks] for r in records])
            scores[label] = s
            cells = [f"{s[:, j].mean():.1f} ± {s[:, j].std():.1f}" for j in range(len(tasks))]
            lines.append(f"| {label} | " + " | ".join(cells) + f" | {s.mean():.1f} |")
        lines += ["", compare(scores, f"{method} (ours)")]
        parts.append("\n".join(lines))
    if machines:
        parts.append("Trained on: " + "; ".join(machines_summary(machines)))
    return "\n\n".join(parts)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--methods", nargs="+", default=["srcp", "hilp", "fb"])
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    p.add_argument("--episodes", type=int, default=100, help="random-skill dataset episodes")
    p.add_argument("--max-episode-steps", type=int, default=None)
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--batch-size", type=int, default=256)
    p.add_argument("--width", type=int, default=256)
    p.add_argument("--checkpoint-every", type=int, default=1000)
    p.add_argument("--eval-episodes", type=int, default=5)
    p.add_argument("--inference-transitions", type=int, default=10_000)
    p.add_argument("--out", default="bench_runs/twin/states")
    p.add_argument("--report-only", action="store_true")
    p.add_argument("--smoke", action="store_true", help="tiny sizes: checks the pipeline")
    return p


def prepare(args: argparse.Namespace) -> tuple[Any, Path]:
    """Collect the random-skill data (resumable) and load it: (dataset, its folder)."""
    from srcp_gym.datasets.collect import collect
    from srcp_sb3.runs import RunConfig, load_run_dataset

    data = Path(args.out) / "data" / DOMAIN / "random_skill"
    collect(DOMAIN, "random_skill", args.episodes, out=data, seed=0, workers=0,
            max_episode_steps=args.max_episode_steps, progress=False)
    return load_run_dataset(RunConfig(domain=DOMAIN, dataset=str(data),
                                      obs_type="states")), data


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    if args.smoke:
        for k, v in SMOKE.items():
            setattr(args, k, v)
    out = Path(args.out)
    if not args.report_only:
        dataset, data = prepare(args)
        # Seed by seed, so that a partial run has every method.
        for seed in args.seeds:
            for method in args.methods:
                run_cell(args, dataset, data, method, seed, out)
    for method in args.methods:
        plot_losses(out, method, args.seeds)
    print(report(out, args.methods))


if __name__ == "__main__":
    main()
