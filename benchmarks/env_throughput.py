"""Frames per second of the SRCP pixel envs against raw dm_control stepping and rendering.

Both sides do the same work per frame: one control step (all physics sub-steps) and one
64x64 render of the observation camera with the same look. Our side also assembles the frame
stack and computes the rewards of all tasks. Run: `python benchmarks/env_throughput.py`.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import srcp_gym
from srcp_gym.rendering import configure_model_for_quality
from srcp_sb3.common.hardware import machine_line

FAST_FLAGS = {"shadow": False, "reflection": False}


def ours(domain: str, quality: str, steps: int) -> float:
    env = srcp_gym.SRCPEnv(domain, render_quality=quality)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, *env.action_space.shape))
    start = time.perf_counter()
    for a in actions:
        env.step(a)
    return steps / (time.perf_counter() - start)


def raw(domain: str, quality: str, steps: int) -> float:
    d = srcp_gym.make_domain(domain)
    configure_model_for_quality(d.physics, quality)
    physics, n_sub, cam = d.physics, d.n_sub_steps, d.camera_id
    flags = FAST_FLAGS if quality == "fast" else None
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, d.action_dim))
    physics.render(64, 64, camera_id=cam, render_flag_overrides=flags)  # GL context warm-up
    start = time.perf_counter()
    for a in actions:
        physics.set_control(a)
        physics.step(n_sub)
        physics.render(64, 64, camera_id=cam, render_flag_overrides=flags)
    return steps / (time.perf_counter() - start)


def measure(domains: list[str], looks: list[str], steps: int, rounds: int = 1
            ) -> list[dict]:
    """One row per domain and look: raw and our frames per second of each round (raw first,
    then ours, alternating, so that a slow spell of the machine hits both sides)."""
    rows = []
    for domain in domains:
        for look in looks:
            fps = [(raw(domain, look, steps), ours(domain, look, steps)) for _ in range(rounds)]
            rows.append({"domain": domain, "look": look, "steps": steps,
                         "raw_fps": [r for r, _ in fps], "ours_fps": [o for _, o in fps]})
    return rows


def ratio(row: dict) -> float:
    """Ours/raw of a row: the median over its rounds of each round's ratio."""
    return float(np.median(np.divide(row["ours_fps"], row["raw_fps"])))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--domains", nargs="+", default=["walker", "cheetah", "quadruped"])
    parser.add_argument("--looks", nargs="+", default=["default", "fast"])
    args = parser.parse_args()
    print(f"{'domain':<10} {'look':<8} {'raw fps':>9} {'ours fps':>9} {'ours/raw':>9}")
    rows = measure(args.domains, args.looks, args.steps, args.rounds)
    for row in rows:
        print(f"{row['domain']:<10} {row['look']:<8} {np.median(row['raw_fps']):9.1f} "
              f"{np.median(row['ours_fps']):9.1f} {ratio(row):9.3f}")
    print(f"worst ratio ours/raw: {min(map(ratio, rows)):.3f} (target >= 0.95)")
    print(f"machine: {machine_line()}")


if __name__ == "__main__":
    main()
