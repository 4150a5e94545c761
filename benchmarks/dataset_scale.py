"""Scale benchmark of srcp_gym.datasets: memory-mapped sampling and rendering throughput.

1. Builds a synthetic pixel dataset of ``--frames`` frames (default 1M = 11.4 GiB on disk;
   frames are filled cheaply, not rendered) as a memory-mapped frame store, then samples
   batches of ``--batch-size`` stacked observations (obs, next_obs, future_obs, goal) for
   ``--seconds`` and reports batches/s and the peak resident set size (must stay < 4 GiB).
2. Trains SRCP (the authors' full-size networks) on that store for ``--train-steps`` steps
   at the same batch size in ``--precision`` (default bf16), with the next batch prefetched
   in a background thread, and reports the share of a step that sampling takes: on its own
   (sampling ms / step ms) and what prefetching leaves exposed (time spent waiting for a
   batch / training time; it must stay <= 5%).
3. Renders a small collected walker dataset with 1 and 2 worker processes, default and fast
   look, and reports frames/s.

    python benchmarks/dataset_scale.py                   # the full-size run
    python benchmarks/dataset_scale.py --frames 100000 --seconds 10 --render-steps 100
    python benchmarks/dataset_scale.py --frames 20000 --seconds 3 --skip-render --train-steps 2
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import srcp_gym  # noqa: E402,F401  (picks the headless GL backend)
from srcp_gym.datasets import OfflineDataset, collect, render_dataset  # noqa: E402
from srcp_gym.datasets.frames import build_store, default_settings  # noqa: E402
from srcp_sb3.common.hardware import machine_line  # noqa: E402


def rss_now_gib() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 2**20
    return float("nan")


def rss_peak_gib() -> float:
    """Peak RSS since the last reset_peak() (VmHWM), else since start (ru_maxrss)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 2**20
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20


def reset_peak() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def build_synthetic(directory: Path, n_frames: int, episode_len: int) -> OfflineDataset:
    steps = [episode_len + 1] * (n_frames // (episode_len + 1))
    if n_frames - sum(steps) > 0:  # at least --frames frames
        steps.append(max(2, n_frames - sum(steps)))
    settings = default_settings("walker")
    base = np.random.default_rng(0).integers(0, 256, (4096, 3, 64, 64), dtype=np.uint8)

    def fill(start, stop):
        return base[: stop - start] + np.uint8(start // 4096 % 256)

    t = time.perf_counter()
    store = build_store(directory / "pixels" / "64px-cam0-default", settings, steps, fill)
    build_s = time.perf_counter() - t
    lengths = np.asarray(steps) - 1
    n = int(sum(steps))
    action = np.random.default_rng(1).uniform(-1, 1, (n, 6)).astype(np.float32)
    ds = OfflineDataset(domain="walker", obs_type="pixels", lengths=lengths, action=action,
                        frames=store, render_settings=settings)
    print(f"built {n:,} frames ({n * 12288 / 2**30:.1f} GiB) in {build_s:.1f} s "
          f"({n * 12288 / 2**20 / build_s:.0f} MiB/s)")
    return ds


def bench_sampling(ds: OfflineDataset, batch_size: int, seconds: float) -> dict:
    rng = np.random.default_rng(0)
    ds.sample(batch_size, rng)  # warm-up
    peak_reset = reset_peak()
    rss0 = rss_now_gib()
    n, t0 = 0, time.perf_counter()
    times = []
    while time.perf_counter() - t0 < seconds:
        t = time.perf_counter()
        batch = ds.sample(batch_size, rng)
        times.append(time.perf_counter() - t)
        n += 1
    wall = time.perf_counter() - t0
    assert batch["obs"].shape == (batch_size, 9, 64, 64)
    return {"n_frames": ds.n_steps, "batches": n, "batches_per_s": n / wall,
            "ms_median": 1e3 * float(np.median(times)),
            "ms_p95": 1e3 * float(np.percentile(times, 95)), "rss_start_gib": rss0,
            "rss_peak_gib": rss_peak_gib(), "peak_is_phase": peak_reset,
            "lifetime_peak_gib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20}


def bench_training(ds: OfflineDataset, batch_size: int, steps: int, precision: str) -> dict:
    """ms per gradient step and the time ``learn`` waited for prefetched batches."""
    import torch
    from stable_baselines3.common.logger import configure

    from srcp_sb3 import SRCP

    ds.tasks = srcp_gym.DOMAINS["walker"].tasks
    model = SRCP("CnnPolicy", None, dataset=ds, batch_size=batch_size, seed=0, device="cpu",
                 precision=precision)
    model.set_logger(configure(None, []))
    model.learn(1, log_interval=0)  # warm-up (kernel selection)
    waited = []
    original = model._learn_loop

    def loop(*args, **kwargs):
        original(*args, **kwargs)
        waited.append(model._prefetcher.waited)

    model._learn_loop = loop
    t = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False, log_interval=0)
    seconds = time.perf_counter() - t
    return {"step_ms": 1e3 * seconds / steps, "waited_ms": 1e3 * waited[0] / steps,
            "threads": torch.get_num_threads(), "precision": precision}


def bench_render(work: Path, episodes: int, steps: int) -> list[tuple]:
    data = work / "render_src"
    collect("walker", "random", episodes, out=data, workers=0, max_episode_steps=steps,
            progress=False)
    rows = []
    for quality in ("default", "fast"):
        for workers in (1, 2):
            shutil.rmtree(data / "pixels", ignore_errors=True)
            rep = render_dataset(data, "walker", render_quality=quality, workers=workers,
                                 progress=False)
            busy = rep.worker_seconds / min(workers, episodes)  # start-up excluded
            rows.append((quality, workers, rep.rendered_frames, rep.seconds,
                         rep.frames_per_second, rep.rendered_frames / busy,
                         rep.frames_per_worker_second))
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--frames", type=int, default=1_000_000)
    p.add_argument("--episode-length", type=int, default=1000)
    p.add_argument("--batch-size", type=int, default=512)
    p.add_argument("--seconds", type=float, default=30.0, help="sampling duration")
    p.add_argument("--dir", default=None, help="work directory (default: a temporary one)")
    p.add_argument("--keep", action="store_true", help="keep the synthetic store")
    p.add_argument("--render-episodes", type=int, default=4)
    p.add_argument("--render-steps", type=int, default=100, help="steps per render episode")
    p.add_argument("--skip-render", action="store_true")
    p.add_argument("--train-steps", type=int, default=4, help="timed training steps (0: skip)")
    p.add_argument("--precision", default="bf16", choices=["fp32", "bf16"])
    args = p.parse_args()

    work = Path(args.dir or tempfile.mkdtemp(prefix="srcp_bench_"))
    work.mkdir(parents=True, exist_ok=True)
    free = shutil.disk_usage(work).free
    need = args.frames * 12288 * 1.05
    if free < need:
        sys.exit(f"{work} has {free / 2**30:.1f} GiB free; {need / 2**30:.1f} GiB needed.")
    try:
        ds = build_synthetic(work / "synthetic", args.frames, args.episode_length)
        s = bench_sampling(ds, args.batch_size, args.seconds)
        train = bench_training(ds, args.batch_size, args.train_steps, args.precision) \
            if args.train_steps > 0 else None
        ds.close()
        del ds
        render_rows = [] if args.skip_render else bench_render(
            work, args.render_episodes, args.render_steps)
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)

    per_batch = 1.0 / s["batches_per_s"]
    print()
    print(f"machine: {machine_line()}")
    print(f"Sampling, {s['n_frames']:,} frames on disk, batch {args.batch_size} "
          f"(obs + next_obs + future_obs + goal, each (B, 9, 64, 64) uint8):")
    print("| metric | value |")
    print("| --- | --- |")
    print(f"| batches / s | {s['batches_per_s']:.1f} ({s['batches']} in {args.seconds:.0f} s) |")
    print(f"| ms / batch (median, p95) | {s['ms_median']:.1f}, {s['ms_p95']:.1f} |")
    if train is not None:
        step_s = train["step_ms"] / 1e3
        print(f"| SRCP training step, batch {args.batch_size}, {train['precision']}, "
              f"{train['threads']} threads (same run) | {train['step_ms']:.0f} ms |")
        print(f"| sampling / training step (no prefetch) | {100 * per_batch / step_s:.1f} % |")
        share = 100 * train["waited_ms"] / train["step_ms"]
        print(f"| waiting for a batch / training step (prefetch) | {share:.2f} % "
              f"({'ok' if share <= 5 else 'OVER 5%'}) |")
    label = "peak RSS while sampling" if s["peak_is_phase"] else "peak RSS (whole run)"
    print(f"| {label} | {s['rss_peak_gib']:.2f} GiB |")
    print(f"| peak RSS (whole process) | {s['lifetime_peak_gib']:.2f} GiB |")
    ok = s["lifetime_peak_gib"] < 4.0
    print(f"| under 4 GiB | {'yes' if ok else 'NO'} |")
    if render_rows:
        print()
        print(f"Rendering walker, {args.render_episodes} episodes x {args.render_steps + 1} "
              "frames (wall includes worker start-up):")
        print("| look | workers | frames | wall s | frames/s (wall) | frames/s (excl. start-up) "
              "| frames/s per worker |")
        print("| --- | --- | --- | --- | --- | --- | --- |")
        for q, w, n, sec, fps, busy, fpw in render_rows:
            print(f"| {q} | {w} | {n} | {sec:.1f} | {fps:.0f} | {busy:.0f} | {fpw:.0f} |")
    if not ok:
        sys.exit(1)


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    main()
