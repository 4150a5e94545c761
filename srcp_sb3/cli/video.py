"""``srcp video``: a gif/mp4 of one zero-shot episode."""

from __future__ import annotations

import argparse
from pathlib import Path

from srcp_gym.datasets.cli import SEED_HELP, non_negative_int


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("video", help="a gif/mp4 of one zero-shot episode")
    p.add_argument("--run", required=True)
    p.add_argument("--task", required=True)
    p.add_argument("--out", default=None, help="output .gif or .mp4 (default <run>/<task>.gif)")
    p.add_argument("--seed", type=non_negative_int, default=0, help=SEED_HELP)
    p.add_argument("--max-steps", type=int, default=None)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from ..runs import RunConfig, load_run_dataset, load_run_model, make_eval_env
    from ..visualization import record_episode

    cfg = RunConfig.load(args.run)
    dataset = load_run_dataset(cfg)
    _, model = load_run_model(args.run, dataset=dataset, device=cfg.device)
    z = model.infer_skill(task=args.task)
    env = make_eval_env(cfg, args.task)
    out = Path(args.out or Path(args.run) / f"{args.task}.gif")
    path, ret = record_episode(model, env, z, out, seed=args.seed, max_steps=args.max_steps)
    print(f"Episode return {ret:.1f}; video: {path}")
    return 0
