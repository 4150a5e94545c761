"""Soak: SRCP trains for many steps on a tiny pixel dataset with flat memory and no NaN.

Trains SRCP (the default method, tiny networks) on a small walker pixel dataset for
``--steps`` gradient steps, sampling the process's resident memory (RSS) every ``--every``
steps. After ``--warmup`` steps (allocator and optimiser state settle), RSS may not grow by
more than ``--max-growth`` (5%), and every logged loss must stay finite. Prints the curve,
writes ``soak.json`` (with the machine record) and ``soak.png`` under ``--out``, and exits 1
when a bound is broken.

    python benchmarks/soak.py                        # 10k steps, a few minutes on 2 cores
    python benchmarks/soak.py --steps 1500 --every 250 --warmup 500   # the slow test's size
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

TINY = dict(repr_dim=32, n_filters=8, encoder_hidden_dim=32, icm_hidden_dim=32,
            sf_hidden_dim=32, sf_embed_dim=32, phi_hidden_dim=32, backward_hidden_dim=32,
            actor_hidden_dim=32, actor_embed_dim=32, t_dim=8)


def rss_mib() -> float:
    """Current resident memory of this process (not the peak)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=10_000)
    ap.add_argument("--every", type=int, default=500, help="RSS sample interval (steps)")
    ap.add_argument("--warmup", type=int, default=1000, help="steps before the baseline RSS")
    ap.add_argument("--max-growth", type=float, default=0.05)
    ap.add_argument("--batch-size", type=int, default=16)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default="bench_runs/soak")
    args = ap.parse_args(argv)
    if args.warmup >= args.steps or args.every < 1:
        ap.error("--warmup must be below --steps, and --every positive")

    import torch
    from stable_baselines3.common.logger import configure

    from srcp_gym.atomic import save_figure, write_json_atomic
    from srcp_gym.datasets import collect, load_dataset, render_dataset
    from srcp_sb3 import SRCP
    from srcp_sb3.common.hardware import machine, machine_line

    torch.set_num_threads(args.threads)
    out = Path(args.out)
    data = out / "data" / "walker" / "random_skill"
    collect("walker", "random_skill", 4, out=data, max_episode_steps=100, workers=0,
            progress=False)
    look = {"image_size": 32, "render_quality": "fast"}
    render_dataset(data, "walker", workers=0, progress=False, **look)
    dataset = load_dataset(data, "walker", "pixels", progress=False, **look)
    model = SRCP("CnnPolicy", None, dataset=dataset, batch_size=args.batch_size, seed=0,
                 policy_kwargs=TINY, z_dim=8, inference_samples=200)
    model.set_logger(configure(None, []))
    curve: list[tuple[int, float]] = [(0, rss_mib())]
    finite = True
    for done in range(args.every, args.steps + 1, args.every):
        model.train(gradient_steps=args.every, batch_size=args.batch_size)
        finite &= all(math.isfinite(v) for v in model.last_losses.values())
        curve.append((done, rss_mib()))
        print(f"step {done:6d}: RSS {curve[-1][1]:7.1f} MiB", flush=True)
    base = next(r for s, r in curve if s >= args.warmup)
    growth = max(r for s, r in curve if s >= args.warmup) / base - 1
    ok = finite and growth <= args.max_growth
    result = {"steps": args.steps, "every": args.every, "warmup": args.warmup,
              "batch_size": args.batch_size, "curve": curve, "growth_after_warmup": growth,
              "max_growth": args.max_growth, "losses_finite": finite, "ok": ok,
              "machine": machine()}
    write_json_atomic(out / "soak.json", result)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.2))
    ax.plot([s for s, _ in curve], [r for _, r in curve], marker="o", ms=3)
    ax.axvline(args.warmup, color="grey", ls=":", label="end of warm-up")
    ax.axhline(base * (1 + args.max_growth), color="tab:red", ls="--",
               label=f"+{100 * args.max_growth:.0f}% bound")
    ax.set(xlabel="gradient step", ylabel="resident memory (MiB)",
           title=f"SRCP soak, tiny pixels, batch {args.batch_size}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, out / "soak.png")
    print(f"RSS growth after warm-up: {100 * growth:+.2f}% (bound {100 * args.max_growth:.0f}%)"
          f"; losses finite: {finite}; {'OK' if ok else 'FAILED'}")
    print(f"machine: {machine_line(result['machine'])}")
    print(json.dumps({"soak_ok": ok}))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
