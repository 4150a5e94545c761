"""Does exploration give better data? Coverage of each agent's data, and zero-shot returns of
SRCP and HILP pretrained on RND data against random-skill data of the same size.

1. **Coverage.** Collects ``--steps`` env steps (states) with ``random``, ``random_skill``
   and the exploration agents (RND, APT, Proto, APS by default; trained online,
   reward-free) on the point-mass maze and on walker, and reports the share of a 50×50 grid
   visited: maze (x, y); walker (root x-velocity, torso height). A heatmap per agent is drawn.
2. **Downstream.** Pretrains SRCP and HILP (``zero_shot_small``'s sizes and protocol) on the
   RND data and on the random-skill data, ``--seeds`` seeds each, and evaluates zero-shot on
   the domain's four tasks. A task whose reward never appears in the data cannot be inferred;
   it is reported as "no reward in the data", not as a return.

    python benchmarks/exploration.py                    # README numbers
    python benchmarks/exploration.py --steps 2000 --train-steps 20 --seeds 0 \
        --agents rnd --domains point_mass_maze --eval-episodes 1 --out /tmp/expl_quick

The exploration agents use URLB's hyperparameters except the sizes: hidden 256 and batch 256
instead of 1024/1024 (``--full-networks`` for URLB's), so that an agent trains in minutes.
Resumable: collections resume from their checkpoints, finished runs are kept.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

ONLINE_SMALL = {"hidden_dim": 256, "batch_size": 256}
COVERAGE_AGENTS = ["random", "random_skill", "rnd", "apt", "proto", "aps"]
DOMAINS = ["point_mass_maze", "walker"]
STEPS, BINS = 30_000, 50  # env steps per dataset; cells per axis of the coverage grid
DOWNSTREAM_DATA, DOWNSTREAM_METHODS, SEEDS = ["rnd", "random_skill"], ["srcp", "hilp"], [0, 1, 2]
TRAIN_STEPS, BATCH_SIZE, EVAL_EPISODES, INFERENCE = 3000, 256, 5, 10_000


def collect_one(domain: str, agent: str, steps: int, out: str, full: bool, seed: int = 0
                ) -> dict:
    """One dataset (resumable); returns its time and size."""
    import torch

    from srcp_gym.datasets.collect import collect
    from srcp_gym.datasets.online import is_online_agent
    from srcp_gym.domains import get_domain_class

    torch.set_num_threads(1)
    data = Path(out) / "data" / domain / agent
    timing = data / "collect_time.json"
    if timing.exists():
        return json.loads(timing.read_text())
    t = time.perf_counter()
    episode = get_domain_class(domain).steps_per_episode()
    if is_online_agent(agent):
        from srcp_sb3.exploration.collect import collect_online

        collect_online(domain, agent, steps, out=data, seed=seed, progress=False,
                       agent_options=None if full else dict(ONLINE_SMALL),
                       checkpoint_every=max(episode, steps // 4))
    else:
        collect(domain, agent, -(-steps // episode), out=data, seed=seed, workers=0,
                progress=False)
    from srcp_gym.atomic import write_json_atomic
    from srcp_sb3.common.hardware import machine

    result = {"seconds": time.perf_counter() - t, "agent": agent, "domain": domain,
              "machine": machine()}
    write_json_atomic(timing, result)
    return result


def coverage_table(args, out: Path) -> dict[str, dict[str, float]]:
    from srcp_gym.datasets.coverage import dataset_coverage, plot_coverage

    shares: dict[str, dict[str, float]] = {}
    for domain in args.domains:
        grids = {}
        for agent in args.agents:
            share, grid = dataset_coverage(out / "data" / domain / agent / "buffer", domain,
                                           args.bins)
            shares.setdefault(agent, {})[domain] = share
            grids[agent] = grid
        picture = plot_coverage(grids, domain, out / f"coverage_{domain}.png")
        print(f"coverage picture: {picture}")
    return shares


def downstream(args, out: Path, pool) -> list:
    """(domain, data, method, seed, seconds, result path, tasks without reward) per run."""
    cells = [(d, data, m, s) for d in args.domains for data in args.downstream_data
             for m in args.methods for s in args.seeds]
    futures = {}
    for domain, data, method, seed in cells:
        ns = downstream_args(domain, args.train_steps, args.batch_size, args.eval_episodes,
                             args.inference_transitions)
        folder = out / "zero_shot" / domain / data
        futures[(domain, data, method, seed)] = pool.submit(
            train_cell, ns, str(out / "data" / domain / data), method, seed, str(folder))
    rows = []
    for cell, future in futures.items():
        seconds, path, missing = future.result()
        rows.append((*cell, seconds, path, missing))
        print(f"{cell}: {seconds:.0f} s training" + (f"; no reward in the data for {missing}"
                                                     if missing else ""), flush=True)
    return rows


def downstream_args(domain: str, train_steps: int = TRAIN_STEPS, batch_size: int = BATCH_SIZE,
                    eval_episodes: int = EVAL_EPISODES, inference: int = INFERENCE):
    """zero_shot_small.py's protocol on ``domain`` at these sizes."""
    from zero_shot_small import build_parser

    return build_parser().parse_args(
        ["--domain", domain, "--steps", str(train_steps), "--batch-size", str(batch_size),
         "--eval-episodes", str(eval_episodes), "--inference-transitions", str(inference)])


def train_cell(ns, data: str, method: str, seed: int, folder: str):
    """Pretrain, then evaluate task by task: a task whose reward never varies in the data
    cannot be inferred (``infer_skill`` refuses), and is listed instead of evaluated."""
    from zero_shot_small import train_run

    import srcp_gym
    from srcp_sb3.runs import evaluate_run

    seconds, run = train_run(ns, data, method, seed, folder)
    missing_file = run / "no_reward_tasks.json"
    if missing_file.exists():
        missing = json.loads(missing_file.read_text())
    else:
        missing = []
        for task in srcp_gym.DOMAINS[ns.domain].tasks:
            try:
                evaluate_run(run, tasks=[task], n_episodes=ns.eval_episodes,
                             n_inference=ns.inference_transitions,
                             max_episode_steps=ns.max_episode_steps, progress_bar=False)
            except ValueError as exc:
                if "rewards are equal" not in str(exc):
                    raise
                missing.append(task)
        from srcp_gym.atomic import write_json_atomic

        write_json_atomic(missing_file, missing)
    evals = sorted((run / "eval").glob("*.json"))
    return seconds, (str(evals[-1]) if evals else None), missing


# --- the evidence campaign's units (benchmarks/campaign.py) --------------------------------

def encode_grid(grid: np.ndarray) -> list[str]:
    """A visit-count grid as one line of counts per row: a small, readable result file."""
    return [" ".join(map(str, row)) for row in np.asarray(grid).astype(int)]


def decode_grid(rows: list[str]) -> np.ndarray:
    return np.array([[int(c) for c in row.split()] for row in rows])


def coverage_unit(unit: Any, domain: str, agent: str) -> Any:
    """One agent's dataset on ``domain`` (collected resumably) and its coverage."""
    from srcp_gym.datasets.online import is_online_agent

    online = is_online_agent(agent)

    def run(work: Path) -> dict[str, Any]:
        from srcp_gym.datasets.coverage import dataset_coverage

        out = work / "exploration"
        collected = collect_one(domain, agent, STEPS, str(out), full=False)
        share, grid = dataset_coverage(out / "data" / domain / agent / "buffer", domain, BINS)
        return {"domain": domain, "agent": agent, "steps": STEPS, "bins": BINS,
                "share": share, "visits": encode_grid(grid),
                "collect_seconds": collected["seconds"],
                "agent_options": dict(ONLINE_SMALL) if online else {}}

    return unit("exploration", f"coverage_{domain}_{agent}",
                f"exploration/coverage_{'online' if online else 'scripted'}",
                600 if online else 120, run)


def downstream_unit(unit: Any, domain: str, data: str, method: str, seed: int) -> Any:
    """``method`` pretrained on ``data``'s dataset of ``domain`` with zero_shot_small's
    protocol, evaluated task by task (a task without reward in the data is listed)."""
    def run(work: Path) -> dict[str, Any]:
        from srcp_sb3.evaluation import ZeroShotResult

        out = work / "exploration"
        collect_one(domain, data, STEPS, str(out), full=False)  # the coverage unit's data
        ns = downstream_args(domain)
        seconds, path, missing = train_cell(ns, str(out / "data" / domain / data), method,
                                            seed, str(out / "zero_shot" / domain / data))
        result = ZeroShotResult.load(path) if path else None
        episodes = {} if result is None else result.returns
        return {"domain": domain, "data": data, "method": method, "seed": seed,
                "steps": ns.steps, "batch_size": ns.batch_size,
                "eval_episodes": ns.eval_episodes,
                "inference_transitions": ns.inference_transitions,
                "returns": {t: float(np.mean(e)) for t, e in episodes.items()},
                "episodes": episodes, "no_reward_tasks": missing, "train_seconds": seconds}

    return unit("exploration", f"{domain}_{data}_{method}_s{seed}", f"exploration/{method}",
                450 if method == "srcp" else 200, run)


def units(unit: Any) -> list[Any]:
    """Every agent's coverage on each domain, then the downstream runs seed by seed."""
    return [*(coverage_unit(unit, d, a) for d in DOMAINS for a in COVERAGE_AGENTS),
            *(downstream_unit(unit, d, data, m, s) for s in SEEDS for d in DOMAINS
              for data in DOWNSTREAM_DATA for m in DOWNSTREAM_METHODS)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--domains", nargs="+", default=DOMAINS)
    parser.add_argument("--agents", nargs="+", default=COVERAGE_AGENTS)
    parser.add_argument("--steps", type=int, default=STEPS, help="env steps per dataset")
    parser.add_argument("--bins", type=int, default=BINS)
    parser.add_argument("--full-networks", action="store_true",
                        help="URLB's hidden 1024 / batch 1024 for the exploration agents")
    parser.add_argument("--downstream-data", nargs="+", default=DOWNSTREAM_DATA)
    parser.add_argument("--methods", nargs="+", default=DOWNSTREAM_METHODS)
    parser.add_argument("--seeds", nargs="+", type=int, default=SEEDS)
    parser.add_argument("--train-steps", type=int, default=TRAIN_STEPS)
    parser.add_argument("--batch-size", type=int, default=BATCH_SIZE)
    parser.add_argument("--eval-episodes", type=int, default=EVAL_EPISODES)
    parser.add_argument("--inference-transitions", type=int, default=INFERENCE)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--skip-downstream", action="store_true")
    parser.add_argument("--out", default="bench_runs/exploration")
    args = parser.parse_args()

    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    from srcp_gym.datasets._pool import die_with_parent

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    needed = list(dict.fromkeys(args.agents + ([] if args.skip_downstream
                                               else args.downstream_data)))
    with ProcessPoolExecutor(max(1, args.jobs), mp_context=get_context("spawn"),
                             initializer=die_with_parent, initargs=(os.getpid(),)) as pool:
        futures = {(d, a): pool.submit(collect_one, d, a, args.steps, str(out),
                                       args.full_networks)
                   for d in args.domains for a in needed}
        times = {}
        for (domain, agent), future in futures.items():
            times[(domain, agent)] = future.result()["seconds"]
            print(f"collected {domain}/{agent}: {times[(domain, agent)]:.0f} s", flush=True)
        shares = coverage_table(args, out)
        print(f"\nState coverage ({args.steps} env steps per dataset; share of a "
              f"{args.bins}×{args.bins} grid visited; collection time on this machine):\n")
        print("| agent | " + " | ".join(args.domains) + " |")
        print("| --- | " + " | ".join("---" for _ in args.domains) + " |")
        for agent in args.agents:
            cells = [f"{shares[agent][d]:.1%} ({times[(d, agent)]:.0f} s)" for d in args.domains]
            print(f"| {agent} | " + " | ".join(cells) + " |")
        if args.skip_downstream:
            return
        rows = downstream(args, out, pool)
    report_downstream(args, rows, out)


def report_downstream(args, rows, out: Path) -> None:
    from srcp_gym.atomic import write_json_atomic
    from srcp_sb3.evaluation import ZeroShotResult

    summary = {}
    for domain in args.domains:
        print(f"\nZero-shot returns on {domain} (states), {len(args.seeds)} seeds, "
              f"{args.train_steps} steps at batch {args.batch_size}, {args.eval_episodes} "
              "episodes/task; mean ± std over seeds; '–': the task's reward never varies in "
              "the data, so no skill can be inferred:\n")
        import srcp_gym

        tasks = list(srcp_gym.DOMAINS[domain].tasks)
        print("| data | method | " + " | ".join(tasks) + " |")
        print("| --- | --- | " + " | ".join("---" for _ in tasks) + " |")
        for data in args.downstream_data:
            for method in args.methods:
                sel = [r for r in rows if r[:3] == (domain, data, method)]
                results = [ZeroShotResult.load(r[5]) for r in sel if r[5] is not None]
                per = {t: [res.mean(t) for res in results if t in res.returns] for t in tasks}
                cells = [f"{np.mean(v):.1f} ± {np.std(v):.1f}" if v else "–"
                         for v in per.values()]
                print(f"| {data} | {method} | " + " | ".join(cells) + " |")
                summary[f"{domain}/{data}/{method}"] = per
    write_json_atomic(out / "downstream.json", summary)


if __name__ == "__main__":
    main()
