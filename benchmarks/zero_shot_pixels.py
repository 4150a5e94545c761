"""The paper's claim on pixels at a scale this 2-core CPU can run: SRCP vs HILP vs FB and the
ablations, pretrained on exploratory walker pixels, evaluated zero-shot.

1. **Data.** ``--transitions`` walker transitions collected by our RND agent (online,
   reward-free; URLB's hyperparameters at hidden 256 / batch 256) and the same number by the
   random-skill agent, rendered at 64×64 with the ``--look`` render look (``fast`` by
   default: the same look for training and evaluation).
2. **Pretraining.** Every method with the same budget and seeds: the authors' encoder as it
   is (4 conv layers of 32 filters; the 512-d trunk for the SRCP variants, none for HILP and
   FB: part of the paper's comparison), heads of ``--width`` (256; the authors' are
   1024/512), batch ``--batch-size`` (64; theirs 512), ``--precision`` (bf16: within the fp32
   seed spread in the speed issue's quality gate on states).
3. **Evaluation.** The paper's protocol on the four walker tasks (z from
   ``--inference-transitions`` labelled transitions; each actor in its authors' mode: the DDPG
   mean for HILP, FB and w/o CP, the stochastic sampler for the consistency actor), the same
   models under DMC-GB's ``color_hard``, the linear probe of each encoder onto the physics
   state, and the saliency grid of SRCP next to HILP's and FB's attention.

Prints the tables (mean ± std over seeds per task and average, with rliable's IQM in the
report), the training time per method, and writes the report (learning curves, probe
curves, pictures) under ``--out``. Resumable: collections resume from their checkpoints and
every run is a run folder that continues where it stopped.

    python benchmarks/zero_shot_pixels.py            # the README numbers (≈ 2 h on 2 cores)
    python benchmarks/zero_shot_pixels.py --smoke --out /tmp/zsp   # tiny sizes, a few minutes
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from argparse import Namespace
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

DOMAIN = "walker"


def head_sizes(width: int) -> dict[str, int]:
    """Heads at ``width``; the encoder keeps the authors' sizes (512-d, 32 filters)."""
    return dict(icm_hidden_dim=width, sf_hidden_dim=width, sf_embed_dim=width // 2,
                phi_hidden_dim=width, backward_hidden_dim=width, actor_hidden_dim=width,
                actor_embed_dim=width // 2, taco_hidden_dim=width)


SMOKE = dict(transitions=2000, train_steps=4, batch_size=4, eval_episodes=1,
             inference_transitions=100, max_episode_steps=20, width=16, seeds=[0],
             probe_iterations=20, probe_frames=4, curve_points=0)


def collect_data(agent: str, transitions: int, out: str) -> dict:
    """One physics dataset (resumable): RND online, random_skill by episodes."""
    from exploration import collect_one

    return collect_one(DOMAIN, agent, transitions, out, full=False)


def prepare_data(agent: str, transitions: int, out: str, look: str) -> tuple[float, float]:
    """Collect a dataset, then render its pixels once (both resumable), before any run reads
    it; (collection seconds, render seconds)."""
    from srcp_sb3.runs import RunConfig, load_run_dataset

    collected = collect_data(agent, transitions, out)["seconds"]
    t = time.perf_counter()
    load_run_dataset(RunConfig(domain=DOMAIN, dataset=str(Path(out) / "data" / DOMAIN / agent),
                               obs_type="pixels", render_quality=look))
    return collected, time.perf_counter() - t


def run_cell(ns: Namespace, data: str, method: str, seed: int, folder: str) -> dict:
    """Pretrain (resumable), evaluate clean and under color_hard, probe; returns paths."""
    import torch
    from zero_shot_small import RECORDED_SETTINGS

    from srcp_sb3.analysis.probe import probe_run
    from srcp_sb3.runs import RunConfig, evaluate_run, pretrain

    torch.set_num_threads(ns.threads)
    run = Path(folder) / f"{method}_s{seed}"
    cfg = RunConfig(domain=DOMAIN, dataset=data, method=method, steps=ns.train_steps,
                    seed=seed, obs_type="pixels", batch_size=ns.batch_size,
                    checkpoint_every=max(1, ns.train_steps // 4),
                    eval_every=ns.train_steps // ns.curve_points if ns.curve_points else 0,
                    eval_episodes=1, eval_inference=min(2000, ns.inference_transitions),
                    render_quality=ns.look,
                    precision=ns.precision, device="cpu", policy_kwargs=head_sizes(ns.width),
                    hyperparameters=dict(RECORDED_SETTINGS))
    timing = run / "train_time.json"
    if not (run / "model.zip").exists():
        before = json.loads(timing.read_text())["seconds"] if timing.exists() else 0.0
        t = time.perf_counter()
        pretrain(cfg, run, resume=(run / "config.json").exists(), progress_bar=False,
                 verbose=0)
        from srcp_gym.atomic import write_json_atomic
        from srcp_sb3.common.hardware import machine

        write_json_atomic(timing, {"seconds": before + time.perf_counter() - t,
                                   "machine": machine()})
    timed = json.loads(timing.read_text())
    out = {"seconds": timed["seconds"], "run": str(run), "machine": timed.get("machine")}
    for key, distraction in (("clean", None), ("color_hard", "color_hard")):
        found = sorted((run / "eval").glob("*color_hard*.json" if distraction else "*.json"))
        found = [p for p in found if distraction or "color_hard" not in p.name]
        out[key] = str(found[-1]) if found else str(evaluate_run(
            run, n_episodes=ns.eval_episodes, n_inference=ns.inference_transitions,
            max_episode_steps=ns.max_episode_steps, progress_bar=False,
            distraction=distraction))
    probe_file = run / "analysis" / "probe.json"
    if not probe_file.exists():
        probe_run(run, iterations=ns.probe_iterations, frames_per_episode=ns.probe_frames)
    out["probe"] = str(probe_file)
    return out


def cells(args) -> list[tuple[str, str, int]]:
    """Run order: RND before random_skill, seed by seed, so a partial run has every method."""
    grid = [("rnd", m, s) for s in args.seeds for m in args.methods]
    grid += [("random_skill", m, s) for s in args.seeds for m in args.random_skill_methods]
    return grid


def table(title: str, rows: dict[tuple[str, str], list], tasks: list[str],
          n_seeds: int) -> list[str]:
    """Markdown: mean ± std over seeds per task and of the task average."""
    from srcp_sb3.evaluation import ZeroShotResult

    lines = [f"\n{title}\n", "| data | method | " + " | ".join(tasks) + " | average |",
             "| --- | --- | " + " | ".join("---" for _ in tasks) + " | --- |"]
    for (data, method), paths in rows.items():
        results = [ZeroShotResult.load(p) for p in paths]
        per = np.array([[r.mean(t) for t in tasks] for r in results])
        cols = [f"{per[:, i].mean():.1f} ± {per[:, i].std():.1f}" for i in range(len(tasks))]
        avg = per.mean(axis=1)
        k = len(results)
        only = "" if k == n_seeds else f" ({k} seed{'s' * (k > 1)})"
        lines.append(f"| {data} | {method}{only} | " + " | ".join(cols) +
                     f" | {avg.mean():.1f} ± {avg.std():.1f} |")
    return lines


def attention_pictures(args, out: Path, done: dict) -> Path | None:
    """SRCP's saliency next to HILP's and FB's attention on the same RND frames."""
    from srcp_sb3.runs import RunConfig, load_run_dataset, load_run_model
    from srcp_sb3.visualization import attention_comparison

    runs = {m: done.get(("rnd", m, args.seeds[0])) for m in ("srcp", "hilp", "fb")}
    runs = {m: r["run"] for m, r in runs.items() if r}
    if "srcp" not in runs:
        return None
    cfg = RunConfig.load(runs["srcp"])
    dataset = load_run_dataset(cfg)
    batch = dataset.sample(4, np.random.default_rng(0))
    policies, skills = {}, {}
    for method, run in runs.items():
        _, model = load_run_model(run, dataset=dataset)
        policies[method] = model.policy
        skills[method] = model.infer_skill(task="walk", n_samples=args.inference_transitions)
    path = out / "report" / "attention_walk.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    attention_comparison(policies, batch["obs"], batch["action"], skills, path,
                         title="walker pixels, skill for 'walk'")
    return path


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--transitions", type=int, default=100_000, help="per dataset")
    p.add_argument("--methods", nargs="+",
                   default=["srcp", "hilp", "fb", "srcp_no_se", "srcp_no_cp"])
    p.add_argument("--random-skill-methods", nargs="*", default=["srcp", "hilp"],
                   help="methods also trained on the random-skill data")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--train-steps", type=int, default=1000)
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--width", type=int, default=256, help="hidden width of every head")
    p.add_argument("--precision", default="bf16", choices=["fp32", "bf16"])
    p.add_argument("--look", default="fast", choices=["fast", "default"])
    p.add_argument("--eval-episodes", type=int, default=1, help="per task, clean and distracted")
    p.add_argument("--inference-transitions", type=int, default=10_000)
    p.add_argument("--max-episode-steps", type=int, default=None)
    p.add_argument("--curve-points", type=int, default=2,
                   help="zero-shot evaluations during training (1 episode per task)")
    p.add_argument("--probe-iterations", type=int, default=300)
    p.add_argument("--probe-frames", type=int, default=40, help="frames per episode")
    p.add_argument("--threads", type=int, default=1, help="torch threads per run")
    p.add_argument("--jobs", type=int, default=2, help="runs at once")
    p.add_argument("--smoke", action="store_true", help="tiny sizes: checks the pipeline")
    p.add_argument("--report-only", action="store_true",
                   help="tables and report of the runs finished so far; trains nothing")
    p.add_argument("--out", default="bench_runs/zero_shot_pixels")
    args = p.parse_args(argv)
    if args.smoke:
        for k, v in SMOKE.items():
            setattr(args, k, v)

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    agents = ["rnd"] + (["random_skill"] if args.random_skill_methods else [])
    done: dict[tuple[str, str, int], dict] = {}
    ns = Namespace(**{k: getattr(args, k) for k in (
        "train_steps", "batch_size", "width", "precision", "look", "eval_episodes",
        "inference_transitions", "max_episode_steps", "probe_iterations", "probe_frames",
        "threads", "curve_points")})
    if args.report_only:
        done.update(finished_cells(args, out))
    else:
        train_everything(args, ns, agents, out, done)
    if not done:
        raise SystemExit(f"No finished run under {out}/runs yet.")
    report_all(args, out, done)


def finished_cells(args, out: Path) -> dict[tuple[str, str, int], dict]:
    """The cells whose run is trained, evaluated clean and under color_hard, and probed."""
    found = {}
    for data, method, seed in cells(args):
        run = out / "runs" / data / f"{method}_s{seed}"
        evals = sorted((run / "eval").glob("*.json"))
        hard = [p for p in evals if "color_hard" in p.name]
        clean = [p for p in evals if "color_hard" not in p.name]
        probe = run / "analysis" / "probe.json"
        if (run / "model.zip").exists() and hard and clean and probe.exists():
            timed = json.loads((run / "train_time.json").read_text())
            found[(data, method, seed)] = {"seconds": timed["seconds"], "run": str(run),
                                           "machine": timed.get("machine"),
                                           "clean": str(clean[-1]), "color_hard": str(hard[-1]),
                                           "probe": str(probe)}
    return found


def train_everything(args, ns: Namespace, agents: list[str], out: Path, done: dict) -> None:
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from multiprocessing import get_context

    from srcp_gym.datasets._pool import die_with_parent

    jobs = max(1, args.jobs)
    with ProcessPoolExecutor(jobs, mp_context=get_context("spawn"),
                             initializer=die_with_parent, initargs=(os.getpid(),)) as pool:
        preparing = {pool.submit(prepare_data, a, args.transitions, str(out), args.look): a
                     for a in agents}
        ready: set[str] = set()
        queue, running = cells(args), {}
        while queue or running or preparing:
            # Runs of a ready dataset fill the free workers, in ``cells`` order: RND's first
            # once it is ready; random_skill's may start while RND is still collecting.
            while jobs - len(preparing) - len(running) > 0:
                cell = next((c for c in queue if c[0] in ready), None)
                if cell is None:
                    break
                queue.remove(cell)
                running[pool.submit(run_cell, ns, str(out / "data" / DOMAIN / cell[0]),
                                    cell[1], cell[2], str(out / "runs" / cell[0]))] = cell
            finished, _ = wait([*preparing, *running], return_when=FIRST_COMPLETED)
            for future in finished:
                if future in preparing:
                    agent = preparing.pop(future)
                    collected, rendered = future.result()
                    ready.add(agent)
                    print(f"{agent}: collected in {collected:.0f} s, rendered in "
                          f"{rendered:.0f} s", flush=True)
                else:
                    cell = running.pop(future)
                    done[cell] = future.result()
                    print(f"{cell}: {done[cell]['seconds']:.0f} s training", flush=True)


def machines_trained_on(results) -> list[str]:
    """Summary lines naming each machine that trained the runs (and its load then)."""
    from srcp_sb3.common.hardware import machines_summary

    return ["\nTrained on:", *machines_summary([r.get("machine") for r in results])]


def report_all(args, out: Path, done: dict) -> None:
    import srcp_gym

    tasks = list(srcp_gym.DOMAINS[DOMAIN].tasks)
    groups: dict[tuple[str, str], list[int]] = {}  # in ``cells`` order, however runs finished
    for d, m, seed in cells(args):
        if (d, m, seed) in done:
            groups.setdefault((d, m), []).append(seed)
    by = lambda key: {g: [done[(*g, s)][key] for s in seeds]  # noqa: E731
                      for g, seeds in groups.items()}
    setting = (f"{len(args.seeds)} seeds, {args.train_steps} steps at batch {args.batch_size}, "
               f"heads {args.width}, {args.precision}, look {args.look!r}, "
               f"{args.eval_episodes} episodes per task; mean ± std over seeds")
    n = len(args.seeds)
    lines = table(f"Zero-shot returns, walker pixels ({setting}):", by("clean"), tasks, n)
    lines += table("Under DMC-GB color_hard (the same models):", by("color_hard"), tasks, n)
    lines += ["\n| data | method | training time per run (s) | probe validation MSE (1 = mean) |",
              "| --- | --- | --- | --- |"]
    for (data, method), seeds in groups.items():
        secs = [done[(data, method, s)]["seconds"] for s in seeds]
        mse = [json.loads(Path(done[(data, method, s)]["probe"]).read_text())["final_val_mse"]
               for s in seeds]
        only = "" if len(seeds) == len(args.seeds) else f" (seeds {seeds} only)"
        lines.append(f"| {data} | {method}{only} | {np.mean(secs):.0f} | {np.mean(mse):.3f} ± "
                     f"{np.std(mse):.3f} |")
    lines += machines_trained_on(done.values())
    print("\n".join(lines))
    from srcp_gym.atomic import write_text_atomic

    write_text_atomic(out / "summary.md", "\n".join(lines) + "\n")

    from srcp_sb3.report import write_report

    picture = attention_pictures(args, out, done)
    report = write_report([r["run"] for r in done.values()], out / "report")
    print(f"\nReport: {report}" + (f"; attention grid: {picture}" if picture else ""))



if __name__ == "__main__":
    main()
