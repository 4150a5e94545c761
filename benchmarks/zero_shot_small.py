"""SRCP vs HILP vs FB, side by side, on a small state dataset this 2-core CPU can train on.

Collects a reward-free walker dataset with the random-skill agent (states; the observation
is the 24-d walker state), pretrains every method with the same budget and seeds, evaluates
each zero-shot on all four walker tasks with the paper's protocol (z from 10,000 labelled
transitions; each actor in its authors' evaluation mode: the DDPG mean for HILP and FB, the
stochastic sampler for SRCP), and prints the table (mean ± std over seeds per task, domain
average), each method's average with a 95% bootstrap interval over seeds, the probability
that SRCP beats each baseline, and the training time per method. A "random actions" column,
evaluated the same way, shows what no learning gets.

    python benchmarks/zero_shot_small.py                  # README numbers, 3000 steps
    python benchmarks/zero_shot_small.py --steps 8000     # README numbers, 8000 steps
    python benchmarks/zero_shot_small.py --precision bf16 # the bf16 quality gate, 3000 steps
    python benchmarks/zero_shot_small.py --steps 20 --seeds 0 --episodes 4 --eval-episodes 1 \
        --max-episode-steps 50 --out /tmp/zs_quick        # a smoke run in a minute

Everything uses the authors' hyperparameters (docs/design.md §4/§5: learning rate 1e-4, τ, the loss
weights) except the sizes: batch 256 instead of 512, and hidden widths of 256 instead of
1024/512, so that a run takes minutes. Each run is a run folder under ``--out``; an
interrupted benchmark resumes where it stopped (finished runs and evaluations are kept).
``--threads`` limits torch's threads per run (default 1) and ``--jobs`` runs that many runs
at once (default 2, one per core of the development machine).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

#: The campaign's recorded units ran with the φ targets moved after the optimiser step, the
#: default until 2026-12-22 (now the authors' timing, inside the loss): pinned, so that a
#: unit run today pairs with the landed ones (docs/benchmarks/index.md, "Target timing").
RECORDED_SETTINGS: dict[str, bool] = {"phi_targets_in_loss": False}

SMALL_NETWORKS = dict(
    repr_dim=128, encoder_hidden_dim=256, icm_hidden_dim=256, taco_hidden_dim=256,
    sf_hidden_dim=256, sf_embed_dim=128, phi_hidden_dim=256, backward_hidden_dim=256,
    actor_hidden_dim=256, actor_embed_dim=128,
)


class RandomActions:
    """Reference column: uniform random actions, evaluated with the same protocol."""

    method = "random actions"

    def __init__(self, action_dim: int, seed: int) -> None:
        self.action_dim, self.rng = action_dim, np.random.default_rng(seed)

    def infer_skill(self, rewards, obs):
        return np.zeros(1)

    def set_skill(self, z):
        return self

    def predict(self, obs, deterministic=False):
        return self.rng.uniform(-1, 1, (len(obs), self.action_dim)).astype(np.float32), None


def random_reference(cfg, seeds, n_episodes, max_episode_steps, out: Path):
    """ZeroShotResults of random actions per seed, cached as JSON under ``out``."""
    from srcp_sb3.evaluation import ZeroShotResult, evaluate_zero_shot
    from srcp_sb3.runs import _EnvFactory, load_run_dataset

    results = []
    for seed in seeds:
        path = out / f"random_seed{seed}.json"
        if not path.exists():
            dataset = load_run_dataset(cfg)
            result = evaluate_zero_shot(
                RandomActions(dataset.action_dim, seed), dataset,
                _EnvFactory(cfg, max_episode_steps), list(_tasks(cfg.domain)), seed=seed,
                n_episodes=n_episodes, n_inference=10, progress_bar=False)
            result.save(path)
        results.append(ZeroShotResult.load(path))
    return results


def run_config(args, data: str, method: str, seed: int):
    """The benchmark's RunConfig for one method and seed (``args`` as main's parser)."""
    from srcp_sb3.runs import RunConfig

    return RunConfig(domain=args.domain, dataset=data, method=method,
                     steps=args.steps, seed=seed, obs_type="states",
                     batch_size=args.batch_size,
                     checkpoint_every=args.checkpoint_every or max(1, args.steps // 3),
                     device="cpu", precision=args.precision,
                     hyperparameters={**RECORDED_SETTINGS, **(args.hyperparameters or {})},
                     policy_kwargs={} if args.full_networks else dict(SMALL_NETWORKS))


def train_run(args, data: str, method: str, seed: int, out: str) -> tuple[float, Path]:
    """One run folder, pretrained (resumable); (training seconds, run folder)."""
    import torch

    from srcp_sb3.runs import RunConfig, pretrain

    torch.set_num_threads(args.threads)
    run = Path(out) / "runs" / f"{method}_s{seed}"
    cfg = run_config(args, data, method, seed)
    timing = run / "train_time.json"
    if (run / "config.json").exists() and RunConfig.load(run).steps != args.steps:
        raise SystemExit(f"{run} was trained for {RunConfig.load(run).steps} steps, not "
                         f"{args.steps}: use another --out.")
    if not (run / "model.zip").exists():
        done_before = json.loads(timing.read_text())["seconds"] if timing.exists() else 0
        t = time.perf_counter()
        pretrain(cfg, run, resume=(run / "config.json").exists(), progress_bar=False,
                 verbose=0)
        seconds = done_before + time.perf_counter() - t
        from srcp_gym.atomic import write_json_atomic
        from srcp_sb3.common.hardware import machine

        write_json_atomic(timing, {"seconds": seconds, "machine": machine()})
    return json.loads(timing.read_text())["seconds"], run


def train_and_evaluate(args, data: str, method: str, seed: int, out: str) -> tuple[float, str]:
    """One run folder: pretrain (resumable), then evaluate; (training seconds, result path)."""
    from srcp_sb3.runs import evaluate_run

    seconds, run = train_run(args, data, method, seed, out)
    path = earlier_evaluation(run, args) or evaluate_run(
        run, n_episodes=args.eval_episodes, n_inference=args.inference_transitions,
        max_episode_steps=args.max_episode_steps, progress_bar=False)
    return seconds, str(path)


def earlier_evaluation(run: Path, args) -> Path | None:
    """A finished evaluation of the run's final model with this protocol's settings, if
    one is there (a rerun of the benchmark reuses it; another protocol's file, or one that
    older evaluation code wrote, is not it)."""
    from srcp_sb3.evaluation import EVALUATION_VERSION, ZeroShotResult

    for path in sorted((run / "eval").glob("*.json")):
        r = ZeroShotResult.load(path)
        if r.evaluation_version == EVALUATION_VERSION and (
                r.protocol, r.n_episodes, r.n_inference, r.n_rounds) == (
                "reward", args.eval_episodes, args.inference_transitions, 1) \
                and r.meta.get("steps") == args.steps and not r.settings \
                and (args.max_episode_steps is None
                     or r.meta.get("episode_steps") == args.max_episode_steps):
            return path
    return None


def _tasks(domain: str):
    import srcp_gym

    return srcp_gym.DOMAINS[domain].tasks


def build_parser() -> argparse.ArgumentParser:
    """The benchmark's options; its defaults are the protocol other benchmarks reuse."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--domain", default="walker")
    parser.add_argument("--methods", nargs="+", default=["srcp", "hilp", "fb"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--episodes", type=int, default=100, help="dataset episodes")
    parser.add_argument("--max-episode-steps", type=int, default=None,
                        help="shorter episodes (dataset and evaluation), for smoke runs")
    parser.add_argument("--steps", type=int, default=3000, help="gradient steps per run")
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--checkpoint-every", type=int, default=None,
                        help="steps between checkpoints (default: a third of --steps)")
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument("--inference-transitions", type=int, default=10_000)
    parser.add_argument("--full-networks", action="store_true",
                        help="the authors' widths instead of 256")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--jobs", type=int, default=2, help="runs trained at once")
    parser.add_argument("--hyperparameters", type=json.loads, default=None,
                        help="JSON dict of SRCP arguments for every run, e.g. an option of "
                        "docs/fidelity.md ('{\"cfg_mix\": \"clamped\"}'); use its own --out")
    parser.add_argument("--precision", default="fp32", choices=["fp32", "bf16"],
                        help="training precision (the bf16 quality gate)")
    parser.add_argument("--out", default=None,
                        help="output folder (default bench_runs/zero_shot_small_<steps>)")
    return parser


def main() -> None:
    args = build_parser().parse_args()

    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    from srcp_gym.datasets._pool import die_with_parent
    from srcp_gym.datasets.collect import collect
    from srcp_sb3.evaluation import ZeroShotResult, aggregate, to_markdown
    from srcp_sb3.runs import RunConfig
    from srcp_sb3.statistics import compare

    out = Path(args.out or f"bench_runs/zero_shot_small_{args.steps}"
               + ("" if args.precision == "fp32" else f"_{args.precision}"))
    data = out / "data" / args.domain / "random_skill"
    t = time.perf_counter()
    collect(args.domain, "random_skill", args.episodes, out=data,
            max_episode_steps=args.max_episode_steps, progress=False)
    print(f"dataset: {args.episodes} episodes in {data} ({time.perf_counter() - t:.0f} s)")

    cells = [(m, s) for m in args.methods for s in args.seeds]
    results, train_s = [], {}
    # Spawned workers: no forked torch or OpenGL state.
    with ProcessPoolExecutor(max(1, args.jobs), mp_context=get_context("spawn"),
                             initializer=die_with_parent, initargs=(os.getpid(),)) as pool:
        futures = {cell: pool.submit(train_and_evaluate, args, str(data), *cell, str(out))
                   for cell in cells}
        for (method, seed), future in futures.items():
            seconds, path = future.result()
            result = ZeroShotResult.load(path)
            results.append(result)
            train_s.setdefault(method, []).append(seconds)
            means = ", ".join(f"{k} {result.mean(k):.1f}" for k in result.returns)
            print(f"{method} seed {seed}: {seconds:.0f} s training ({result.mode} actions); "
                  f"{means}", flush=True)
    cfg = RunConfig(domain=args.domain, dataset=str(data), obs_type="states")

    results += random_reference(cfg, args.seeds, args.eval_episodes, args.max_episode_steps,
                                out / "reference")
    print(f"\nZero-shot returns on {args.domain} (states), {len(args.seeds)} seeds, "
          f"{args.steps} steps at batch {args.batch_size}, {args.eval_episodes} episodes/task:\n")
    table = aggregate(results)
    print(to_markdown(table))
    tasks = sorted({k for per in table.values() for k in per})
    scores = {m: np.array([[per[k][i] for k in tasks] for i in range(len(per[tasks[0]]))])
              for m, per in table.items()}
    if "srcp" in scores:
        print("Average over tasks, 95% bootstrap interval over seeds, and the probability of "
              "improvement (rliable's definition):\n")
        print(compare(scores, "srcp"))
    print("| method | training time per run (s) |\n| --- | --- |")
    for method, secs in train_s.items():
        print(f"| {method} | {sum(secs) / len(secs):.0f} |")
    from srcp_sb3.common.hardware import machines_summary

    timed = [json.loads(p.read_text()) for p in (out / "runs").glob("*/train_time.json")]
    print("\nTrained on:\n" + "\n".join(machines_summary([t.get("machine") for t in timed])))

    from srcp_sb3.report import write_report

    report = write_report([*sorted((out / "runs").iterdir()),
                           *sorted((out / "reference").glob("*.json"))], out / "report")
    print(f"\nReport with the bar chart and learning curves: {report}")


if __name__ == "__main__":
    main()
