"""Speed of online collection with an exploration agent at URLB's sizes (hidden 1024, batch
1024, an update every 2 steps), and the extrapolated time of an ExORL-sized dataset.

    python benchmarks/collect_speed.py --agent rnd --device cuda      # in gpu_check.sh
    python benchmarks/collect_speed.py --agent rnd --device cpu --steps 400 --seed-steps 200

Times ``--steps`` env steps after ``--seed-steps`` random ones (the timed part includes the
env stepping, the intrinsic reward, the updates and the episode writes), then prints ms per
env step and the time of 1M and of 5M steps (ExORL: 5,000 episodes of 1,000 steps).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time

from stable_baselines3.common.callbacks import BaseCallback

from srcp_sb3.common.hardware import machine, machine_line


class _Clock(BaseCallback):
    def __init__(self, start: int, stop: int):
        super().__init__()
        self.start, self.stop, self.t0, self.t1 = start, stop, None, None

    def _on_step(self) -> bool:
        if self.num_timesteps == self.start:
            self.t0 = time.perf_counter()
        if self.num_timesteps == self.stop:
            self.t1 = time.perf_counter()
        return True


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--agent", default="rnd")
    ap.add_argument("--domain", default="walker")
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--steps", type=int, default=2000, help="timed env steps")
    ap.add_argument("--seed-steps", type=int, default=1000, help="random steps before updates")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()

    import torch

    from srcp_sb3.exploration.collect import collect_online

    if args.threads:
        torch.set_num_threads(args.threads)
    start = args.seed_steps + 200  # past the first updates' warm-up
    clock = _Clock(start, start + args.steps)
    with tempfile.TemporaryDirectory() as out:
        collect_online(args.domain, args.agent, start + args.steps, out=out, progress=False,
                       max_episode_steps=200, checkpoint_every=10**9, callback=clock,
                       agent_options={"learning_starts": args.seed_steps,
                                      "device": args.device})
    ms = (clock.t1 - clock.t0) / args.steps * 1000
    name = torch.cuda.get_device_name() if args.device.startswith("cuda") else "cpu"
    result = {"agent": args.agent, "domain": args.domain, "device": name, "ms_per_step": ms,
              "hours_1M": ms * 1e6 / 3.6e6, "hours_5M": ms * 5e6 / 3.6e6,
              "threads": torch.get_num_threads(), "machine": machine()}
    print(f"{args.agent} on {args.domain}, {name}: {ms:.1f} ms per env step at URLB's sizes; "
          f"1M steps ≈ {result['hours_1M']:.1f} h, 5M (ExORL) ≈ {result['hours_5M']:.1f} h")
    print(f"machine: {machine_line(result['machine'])}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
