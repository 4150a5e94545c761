"""Steps per second of a real pixel pretraining run, and the time 500k steps would take.

Collects a small walker dataset (random-skill agent), renders it, pretrains SRCP for
``--steps`` gradient steps at ``--batch-size`` on ``--device`` with ``--precision``, and
prints steps/s and the extrapolated time of the paper's 500k steps (the paper: 24.4 h for 5M
steps on an A800, about 2.4 h per 500k).

    python benchmarks/pretrain_speed.py --device cuda --steps 2000 --batch-size 512 --precision bf16
    python benchmarks/pretrain_speed.py --device cpu --steps 10 --batch-size 16 --episodes 2
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from srcp_sb3.common.hardware import machine, machine_line


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--batch-size", type=int, default=512)
    ap.add_argument("--precision", default="fp32", choices=["fp32", "bf16", "fp16"])
    ap.add_argument("--method", default="srcp")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--episode-steps", type=int, default=250)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--out", default="bench_runs/pretrain_speed")
    args = ap.parse_args()

    from srcp_gym.datasets import collect, render_dataset
    from srcp_sb3.runs import RunConfig, pretrain

    out = Path(args.out)
    data = out / "data" / "walker" / "random_skill"
    collect("walker", "random_skill", args.episodes, out=data, workers=args.workers,
            max_episode_steps=args.episode_steps, progress=False)
    t = time.perf_counter()
    render_dataset(data, "walker", render_quality="fast", workers=args.workers, progress=False)
    render_s = time.perf_counter() - t
    run = out / f"run_{args.method}_{args.device}_{args.precision}_{args.batch_size}"
    cfg = RunConfig(domain="walker", dataset=str(data), method=args.method, steps=args.steps,
                    obs_type="pixels", batch_size=args.batch_size, render_quality="fast",
                    checkpoint_every=0, device=args.device, precision=args.precision)
    if (run / "config.json").exists():
        import shutil

        shutil.rmtree(run)
    t = time.perf_counter()
    model = pretrain(cfg, run, progress_bar=False, verbose=0)
    seconds = time.perf_counter() - t
    rate = args.steps / seconds
    peak = None
    import torch

    if model.device.type == "cuda":
        peak = torch.cuda.max_memory_allocated(model.device) / 2**30
        name = torch.cuda.get_device_name(model.device)
    else:
        name = "cpu"
    result = {"device": name, "method": args.method, "precision": args.precision,
              "batch": args.batch_size, "steps": args.steps, "seconds": round(seconds, 1),
              "steps_per_s": round(rate, 2), "hours_per_500k": round(500_000 / rate / 3600, 2),
              "render_s": round(render_s, 1), "peak_gpu_gib": peak, "machine": machine()}
    print("RESULT " + json.dumps(result))
    print(f"{name}: {rate:.2f} steps/s at batch {args.batch_size} ({args.precision}); 500k steps "
          f"would take {result['hours_per_500k']:.2f} h (paper: ~2.4 h per 500k on an A800)")
    print(f"machine: {machine_line(result['machine'])}")


if __name__ == "__main__":
    main()
