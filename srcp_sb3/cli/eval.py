"""``srcp eval``: zero-shot evaluation of a run on its domain's tasks."""

from __future__ import annotations

import argparse

from srcp_gym.datasets.cli import non_negative_int
from srcp_gym.distractions import DISTRACTIONS

from ..constants import DEFAULT_EPISODES, DEFAULT_INFERENCE_TRANSITIONS, DEFAULT_ROUNDS
from .config import Many


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("eval", help="zero-shot evaluation of a run on its domain's tasks")
    p.add_argument("--run", required=True, help="run folder written by `srcp pretrain`")
    p.add_argument("--tasks", action=Many, default=["all"])
    p.add_argument("--episodes", type=int, default=DEFAULT_EPISODES,
                   help="episodes per task (authors' final evaluation: 50)")
    p.add_argument("--inference-transitions", type=int, default=DEFAULT_INFERENCE_TRANSITIONS,
                   help="reward-labelled transitions for skill inference")
    p.add_argument("--protocol", default="reward", choices=["reward", "goal"],
                   help="reward: z from labelled transitions (every domain); goal: z from each "
                   "task's goal observation (point_mass_maze)")
    p.add_argument("--rounds", type=int, default=DEFAULT_ROUNDS,
                   help="rounds per task, each with a fresh skill inference (authors' final "
                   "evaluation: 7 rounds of 50 episodes)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--deterministic", dest="deterministic", action="store_const",
                      const=True, default=None,
                      help="act with the DDPG mean / a fixed sampler noise")
    mode.add_argument("--stochastic", dest="deterministic", action="store_const", const=False,
                      help="act with DDPG's training noise / fresh sampler noise every step "
                      "(default: each actor as its authors evaluate it: DDPG deterministic, "
                      "the consistency sampler stochastic)")
    p.add_argument("--goal-source", default="dataset", choices=["dataset", "target"],
                   help="goal protocol: the dataset observation with the highest task reward "
                   "(authors') or the task's target state at rest")
    p.add_argument("--skill-update", default="per_step", choices=["per_step", "per_episode"],
                   help="goal protocol: recompute the goal skill every step or once per episode")
    p.add_argument("--envs", type=int, default=1, help="parallel environments")
    p.add_argument("--seed", type=non_negative_int, default=None,
                   help="random seed, a non-negative integer (default: the run's)")
    p.add_argument("--checkpoint", default=None, help="a checkpoint file instead of model.zip")
    p.add_argument("--max-episode-steps", type=int, default=None)
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--distraction", default=None, choices=list(DISTRACTIONS),
                   help="evaluate under a DMC-GB distraction (pixel runs; z still from the "
                   "clean dataset); the result gets its own file and report table")
    p.add_argument("--distraction-videos", default=None, metavar="DIR",
                   help="videos for video_easy/video_hard (default: $SRCP_VIDEOS)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from ..evaluation import ZeroShotResult
    from ..runs import evaluate_run

    path = evaluate_run(args.run, tasks=args.tasks, n_episodes=args.episodes,
                        n_inference=args.inference_transitions, n_envs=args.envs,
                        seed=args.seed, checkpoint=args.checkpoint,
                        max_episode_steps=args.max_episode_steps,
                        progress_bar=not args.no_progress, protocol=args.protocol,
                        n_rounds=args.rounds, deterministic=args.deterministic,
                        goal_source=args.goal_source, skill_update=args.skill_update,
                        distraction=args.distraction,
                        distraction_videos=args.distraction_videos)
    result = ZeroShotResult.load(path)
    print(f"Actions: {result.mode}; {result.n_rounds} round(s) of {result.n_episodes} "
          "episode(s) per task.")
    for task, returns in result.returns.items():
        line = f"{task:>20}: {sum(returns) / len(returns):8.1f} over {len(returns)} episode(s)"
        if task in result.success:
            line += f", reached the goal in {100 * np.mean(result.success[task]):.0f}%"
        print(line)
    print(f"Results in {path}")
    return 0
