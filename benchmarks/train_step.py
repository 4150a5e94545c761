"""Milliseconds per SRCP gradient step on pixels, against the same agent as HILP.

Each (method, batch size) runs in its own subprocess so the reported peak memory is
that configuration's own. The networks are the authors' full-size ones (docs/design.md §4);
batches come from a synthetic in-memory uint8 dataset, so the time is the update
itself plus a cheap index gather.

    python benchmarks/train_step.py                      # SRCP and HILP at batch 64 and 256
    python benchmarks/train_step.py --batch-sizes 64 --steps 3 --warmup 1   # quick
    python benchmarks/train_step.py --methods srcp hilp hilp_trunk --device cuda
    python benchmarks/train_step.py --tune-malloc    # glibc keeps freed memory (see below)
    python benchmarks/train_step.py --precision fp32 bf16   # mixed precision side by side
    python benchmarks/train_step.py --compile --device cuda  # each precision also compiled
    python benchmarks/train_step.py --threads 2 --rounds 2 --roofline \
        --authors-python ~/.cache/srcp_twin/venv/bin/python \
        --authors-src ~/.cache/srcp_twin/src              # the authors' agents beside ours

Speed-ups against the authors' code are only printed from the same run: with
``--authors-python`` and ``--authors-src`` (or ``$SRCP_AUTHORS_PYTHON`` and
``$SRCP_AUTHORS_SRC``; set up as ``twin/README.md`` says) the authors' own agent runs through
``twin/authors_speed.py`` at the same batch and thread count, alternating with ours for
``--rounds`` rounds, and the ratio of the medians of that run is printed, with the target
(≥ 2×) stated as met or not met. ``--roofline`` adds FLOPs per step on both sides (one
counting rule, ``flops.py``), this machine's measured peak and the share of it each step
reaches; ``--profile`` prints the top 15 ops of one SRCP step.

On CPU the convolutions run channels-last (SRCP's CPU default; ``--channels-first`` turns
it off). ``--tune-malloc`` runs the workers with ``MALLOC_MMAP_THRESHOLD_`` and
``MALLOC_TRIM_THRESHOLD_`` raised, so glibc reuses freed activation buffers instead of
unmapping them and page-faulting them back in on every step (a large share of the system
time at batch 256). Export the same variables to get that speed in training runs.

"hilp" is SRCP's class with the saliency-dynamics encoder off (SR-trained encoder), a
DDPG actor and the authors' HILP encoder (no trunk); "hilp_trunk" is the same with the
512-d trunk SRCP uses.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
AUTHORS_SPEED = os.path.join(HERE, "twin", "authors_speed.py")
#: Our methods that twin/authors_speed.py has an agent for.
AUTHORS_AGENT = {"srcp": "srcp", "hilp": "hilp", "fb": "fb"}


def method_kwargs(method: str) -> dict:
    from srcp_sb3.methods import PRESETS

    if method == "hilp_trunk":
        return {**PRESETS["hilp"], "encoder_trunk": True}
    return dict(PRESETS[method])


class SyntheticPixels:
    """Minimal OfflineDataset: random uint8 frame stacks, sampled by index."""

    domain = "synthetic"
    obs_type = "pixels"
    frame_stack = 3
    render_settings = None

    def __init__(self, n: int = 1024, shape=(9, 64, 64), action_dim: int = 6, seed: int = 0):
        import numpy as np

        rng = np.random.default_rng(seed)
        self.observation_shape = tuple(shape)
        self.action_dim = action_dim
        self.n_episodes = 1
        self.n_transitions = n - 1
        self._obs = rng.integers(0, 256, (n, *shape), dtype=np.uint8)
        self._act = rng.uniform(-1, 1, (n, action_dim)).astype(np.float32)

    def sample(self, batch_size, rng, p_randomgoal=0.375, future_discount=0.99):
        import numpy as np

        i = rng.integers(0, self.n_transitions, batch_size)
        j = np.minimum(i + rng.geometric(1 - future_discount, batch_size), self.n_transitions)
        return {
            "obs": self._obs[i],
            "action": self._act[i],
            "next_obs": self._obs[i + 1],
            "discount": np.ones(batch_size, np.float32),
            "future_obs": self._obs[j],
            "goal": self._obs[j],
        }


class SyntheticStates(SyntheticPixels):
    """The same, with 24-d float state vectors (walker's size)."""

    obs_type = "states"
    frame_stack = 1

    def __init__(self, n: int = 4096, dim: int = 24, action_dim: int = 6, seed: int = 0):
        import numpy as np

        rng = np.random.default_rng(seed)
        self.observation_shape = (dim,)
        self.action_dim = action_dim
        self.n_episodes = 1
        self.n_transitions = n - 1
        self._obs = rng.normal(size=(n, dim)).astype(np.float32)
        self._act = rng.uniform(-1, 1, (n, action_dim)).astype(np.float32)


#: zero_shot_small's network widths (the state-path benchmark).
SMALL_NETWORKS = dict(
    repr_dim=128, encoder_hidden_dim=256, icm_hidden_dim=256, sf_hidden_dim=256,
    sf_embed_dim=128, phi_hidden_dim=256, backward_hidden_dim=256, actor_hidden_dim=256,
    actor_embed_dim=128,
)


def peak_memory_mb(device) -> float:
    import torch

    if device.type == "cuda":
        return torch.cuda.max_memory_allocated(device) / 2**20
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux


MALLOC_ENV = {"MALLOC_MMAP_THRESHOLD_": str(2**30), "MALLOC_TRIM_THRESHOLD_": str(2**36)}


def step_flops(model, batch: int) -> float:
    """FLOPs of one gradient step: forward, backward and the saliency pass (``flops.py``)."""
    from flops import CountFlops

    with CountFlops() as counter:
        model.train(gradient_steps=1, batch_size=batch)
    return float(counter.total)


def peak_gflops(device: str = "cpu", repeats: int = 5) -> dict[str, float]:
    """This machine's attainable fp32 rate: a large matmul, and the encoder's first two
    convolutions (9→32, 3×3, stride 2 on 64×64; 32→32, 3×3 on 31×31) at batch 256."""
    import torch
    import torch.nn.functional as F

    dev = torch.device(device)

    def rate(fn, flops: float) -> float:
        fn()
        best = float("inf")
        for _ in range(repeats):
            if dev.type == "cuda":
                torch.cuda.synchronize(dev)
            t = time.perf_counter()
            fn()
            if dev.type == "cuda":
                torch.cuda.synchronize(dev)
            best = min(best, time.perf_counter() - t)
        return flops / best / 1e9

    n = 2048
    a, b = torch.randn(n, n, device=dev), torch.randn(n, n, device=dev)
    x1 = torch.randn(256, 9, 64, 64, device=dev).contiguous(memory_format=torch.channels_last)
    w1 = torch.randn(32, 9, 3, 3, device=dev)
    x2 = torch.randn(256, 32, 31, 31, device=dev).contiguous(memory_format=torch.channels_last)
    w2 = torch.randn(32, 32, 3, 3, device=dev)
    conv_flops = 2 * 256 * (32 * 31 * 31 * 9 * 9 + 32 * 29 * 29 * 32 * 9)
    return {"matmul": rate(lambda: a @ b, 2.0 * n**3),
            "conv": rate(lambda: (F.conv2d(x1, w1, stride=2), F.conv2d(x2, w2)), conv_flops)}


def profile_step(model, batch: int, rows: int = 15) -> dict:
    """The top ``rows`` ops of one gradient step by self time (``torch.profiler``): each op's
    self milliseconds and calls, and the step's self time in all."""
    from torch.profiler import ProfilerActivity, profile

    activities = [ProfilerActivity.CPU]
    cuda = model.device.type == "cuda"
    if cuda:
        activities.append(ProfilerActivity.CUDA)
    with profile(activities=activities) as prof:
        model.train(gradient_steps=1, batch_size=batch)
    attr = "self_device_time_total" if cuda else "self_cpu_time_total"
    events = sorted(prof.key_averages(), key=lambda e: -getattr(e, attr))
    return {"device": "cuda" if cuda else "cpu",
            "total_ms": sum(getattr(e, attr) for e in events) / 1000,
            "ops": [{"op": e.key, "self_ms": getattr(e, attr) / 1000, "calls": e.count}
                    for e in events[:rows]]}


def profile_table(profile: dict) -> str:
    """:func:`profile_step`'s record as a markdown table."""
    total, device = profile["total_ms"], profile["device"].upper()
    return "\n".join([f"| op | self {device} | share | calls |", "| --- | --- | --- | --- |",
                      *(f"| `{o['op']}` | {o['self_ms']:.1f} ms | "
                        f"{100 * o['self_ms'] / total:.1f}% | {o['calls']} |"
                        for o in profile["ops"]),
                      "", f"Self {device} time in all: {total / 1000:.3f} s."])


def run_single(method: str, batch: int, steps: int, warmup: int, device: str,
               channels_last: bool | None, threads: int | None, precision: str = "fp32",
               obs_type: str = "pixels", compile: bool = False, roofline: bool = False,
               profile: bool = False) -> dict:
    import numpy as np
    import torch
    from stable_baselines3.common.logger import configure

    from srcp_sb3 import SRCP

    if threads:
        torch.set_num_threads(threads)
    states = obs_type == "states"
    ds = SyntheticStates() if states else SyntheticPixels()
    policy_kwargs = {} if channels_last is None or states else {"channels_last": channels_last}
    if states:
        policy_kwargs.update(SMALL_NETWORKS)
    model = SRCP("MlpPolicy" if states else "CnnPolicy", None, dataset=ds, batch_size=batch,
                 seed=0, device=device, policy_kwargs=policy_kwargs, precision=precision,
                 compile=compile, **method_kwargs(method))
    model.set_logger(configure(None, []))
    dev = model.device
    n_params = sum(p.numel() for p in model.policy.parameters())

    def sync():
        if dev.type == "cuda":
            torch.cuda.synchronize(dev)

    times, first_step_s = [], None
    for i in range(warmup + steps):
        sync()
        t = time.perf_counter()
        model.train(gradient_steps=1, batch_size=batch)
        sync()
        if i == 0:
            first_step_s = time.perf_counter() - t  # with compile: the compile time
        if i >= warmup:
            times.append(1000 * (time.perf_counter() - t))

    # The saliency pass alone (guided forward/backward + mask), for SRCP configurations.
    saliency_ms = None
    if model.uses_saliency:
        p = model.policy
        data = model._batch_to_tensors(ds.sample(batch, np.random.default_rng(1)))
        z = torch.randn(batch, model.z_dim, device=dev)
        sal = []
        for i in range(warmup + max(1, steps // 2)):
            sync()
            t = time.perf_counter()
            p.saliency_obs(p.augment(data["obs"], None, 3), data["action"], z)
            sync()
            if i >= warmup:
                sal.append(1000 * (time.perf_counter() - t))
        saliency_ms = statistics.median(sal)
    flops = step_flops(model, batch) if roofline else None
    table = profile_step(model, batch) if profile else None
    return {
        "gflop_per_step": None if flops is None else flops / 1e9,
        "profile": table,
        "method": method,
        "batch": batch,
        "ms_median": statistics.median(times),
        "ms_min": min(times),
        "saliency_ms": saliency_ms,
        "peak_mb": peak_memory_mb(dev),
        "params_m": n_params / 1e6,
        "device": str(dev),
        "channels_last": getattr(model.policy.encoder, "channels_last", None),
        "obs_type": obs_type,
        "malloc_tuned": all(os.environ.get(k) == v for k, v in MALLOC_ENV.items()),
        "threads": torch.get_num_threads(),
        "precision": precision,
        "compile": compile,
        "first_step_s": first_step_s,
        "losses_finite": all(np.isfinite(v) for v in model.last_losses.values()),
    }


def _result(cmd: list[str], env=None) -> dict:
    out = subprocess.run(cmd, capture_output=True, text=True, env=env)
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("RESULT ")]
    if out.returncode != 0 or not lines:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{out.stdout}{out.stderr}")
    return json.loads(lines[-1][len("RESULT "):])


def ours(args, method: str, batch: int, precision: str, compile: bool = False) -> dict:
    cmd = [sys.executable, os.path.abspath(__file__), "--single", method, str(batch),
           "--steps", str(args.steps), "--warmup", str(args.warmup), "--device", args.device,
           "--precision", precision, "--obs-type", args.obs_type]
    if compile:
        cmd.append("--compile")
    if args.roofline:
        cmd.append("--roofline")
    if args.profile and method == "srcp":
        cmd.append("--profile")
    if args.threads:
        cmd += ["--threads", str(args.threads)]
    if args.channels_first:
        cmd.append("--channels-first")
    return _result(cmd, {**os.environ, **MALLOC_ENV} if args.tune_malloc else None)


def theirs(args, method: str, batch: int) -> dict:
    """The authors' agent through twin/authors_speed.py in their venv (same batch, threads)."""
    cmd = [os.path.expanduser(args.authors_python), AUTHORS_SPEED, "--agent",
           AUTHORS_AGENT[method], "--batch", str(batch), "--steps", str(args.steps),
           "--warmup", str(args.warmup), "--threads", str(args.threads or 2)]
    if args.roofline:
        cmd.append("--flops")
    return _result(cmd, {**os.environ, "SRCP_AUTHORS_SRC": os.path.expanduser(args.authors_src)})


ROOFLINE_HEADER = ("| method | batch | variant | GFLOP / step (ours / theirs) | ms / step (ours / "
                   "theirs) | GFLOP/s (ours / theirs) | share of the matmul peak (ours / "
                   "theirs) |\n| --- | --- | --- | --- | --- | --- | --- |")


def roofline_rows(results: list[dict], authors: list[dict], peak: dict[str, float]
                  ) -> list[str]:
    """One markdown row per (method, batch, variant) that counted its FLOPs: FLOPs, the
    median time over rounds, the rate and its share of ``peak``'s matmul rate, ours / the
    authors' (their row of the same method and batch, where timed)."""
    def cells(flops: float | None, ms: float) -> tuple[str, str, str, str]:
        if flops is None:
            return "-", f"{ms:.0f}", "-", "-"
        rate = flops / (ms / 1000)
        return f"{flops:.1f}", f"{ms:.0f}", f"{rate:.1f}", f"{100 * rate / peak['matmul']:.0f} %"

    rows, seen = [], set()
    for r in results:
        key = (r["method"], r["batch"], r["variant"])
        if key in seen or r.get("gflop_per_step") is None:
            continue
        seen.add(key)
        ms = statistics.median(x["ms_median"] for x in results
                               if (x["method"], x["batch"], x["variant"]) == key)
        ours_cells = cells(r["gflop_per_step"], ms)
        ref = [a for a in authors if a["method"] == r["method"] and a["batch"] == r["batch"]]
        theirs_cells = (cells(ref[0].get("gflop_per_step"),
                              statistics.median(a["median_ms"] for a in ref))
                        if ref else ("-",) * 4)
        rows.append(f"| {r['method']} | {r['batch']} | {r['variant']} | "
                    + " | ".join(f"{o} / {t}" for o, t in zip(ours_cells, theirs_cells))
                    + " |")
    return rows


def print_roofline(args, results: list[dict], authors: list[dict]) -> None:
    """FLOPs per step, achieved GFLOP/s, and their share of this machine's peak (measured
    here, in this process, at the same thread count)."""
    import torch

    if args.threads:
        torch.set_num_threads(args.threads)
    peak = peak_gflops(args.device)
    print(f"\nRoofline: peak fp32 {peak['matmul']:.0f} GFLOP/s (2048² matmul), "
          f"{peak['conv']:.0f} GFLOP/s (the encoder's convolutions, batch 256)")
    print(ROOFLINE_HEADER)
    print("\n".join(roofline_rows(results, authors, peak)))
    for r in results:
        r["peak_gflops"] = peak


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batch-sizes", type=int, nargs="+", default=[64, 256])
    ap.add_argument("--methods", nargs="+", default=["srcp", "hilp"],
                    help="srcp, hilp, hilp_trunk or any SRCP preset name")
    ap.add_argument("--precision", nargs="+", default=["fp32"],
                    choices=["fp32", "bf16", "fp16"], help="one or more; each is timed")
    ap.add_argument("--compile", action="store_true",
                    help="also time each precision with SRCP(compile=True); the first step's "
                    "time (the compile) is printed apart")
    ap.add_argument("--steps", type=int, default=10, help="timed gradient steps")
    ap.add_argument("--warmup", type=int, default=2, help="untimed gradient steps first")
    ap.add_argument("--rounds", type=int, default=1,
                    help="alternate ours and theirs this many times (medians over rounds)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--obs-type", default="pixels", choices=["pixels", "states"],
                    help="states: 24-d observations and zero_shot_small's 256-wide networks")
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    ap.add_argument("--channels-first", action="store_true",
                    help="NCHW convolutions (default: channels-last on CPU)")
    ap.add_argument("--tune-malloc", action="store_true",
                    help="run the workers with glibc's mmap/trim thresholds raised")
    ap.add_argument("--authors-python", default=os.environ.get("SRCP_AUTHORS_PYTHON"),
                    help="python of the authors' venv (benchmarks/twin/README.md; default "
                    "$SRCP_AUTHORS_PYTHON)")
    ap.add_argument("--authors-src", default=os.environ.get("SRCP_AUTHORS_SRC"),
                    help="the authors' exported srcp_zsrl/ (default $SRCP_AUTHORS_SRC)")
    ap.add_argument("--json", help="also write the results to this file")
    ap.add_argument("--roofline", action="store_true",
                    help="count each step's FLOPs, measure this machine's matmul and conv "
                    "peak, and print achieved GFLOP/s as a share of it")
    ap.add_argument("--profile", action="store_true",
                    help="print the top 15 ops of one SRCP step by self time")
    ap.add_argument("--single", nargs=2, metavar=("METHOD", "BATCH"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)

    if args.single:
        res = run_single(args.single[0], int(args.single[1]), args.steps, args.warmup,
                         args.device, False if args.channels_first else None, args.threads,
                         args.precision[0], args.obs_type, args.compile, args.roofline,
                         args.profile)
        print("RESULT " + json.dumps(res))
        return 0
    side_by_side = bool(args.authors_python and args.authors_src)
    if bool(args.authors_python) != bool(args.authors_src):
        ap.error("--authors-python and --authors-src go together")

    variants = [(p, False) for p in args.precision]
    if args.compile:
        variants += [(p, True) for p in args.precision]
    results, authors = [], []
    for batch in args.batch_sizes:
        for method in args.methods:
            for rnd in range(args.rounds):
                for precision, compiled in variants:
                    res = ours(args, method, batch, precision, compiled)
                    res["round"] = rnd
                    res["variant"] = precision + ("+compile" if compiled else "")
                    results.append(res)
                    sal = f"{res['saliency_ms']:.0f}" if res["saliency_ms"] is not None else "-"
                    first = f"; first step {res['first_step_s']:.1f} s" if compiled else ""
                    print(f"ours   {method:>11} {res['variant']} batch {batch:>4} round {rnd}: "
                          f"{res['ms_median']:8.1f} ms/step (min {res['ms_min']:.1f}; saliency "
                          f"pass {sal} ms{first}) peak {res['peak_mb']:6.0f} MB params "
                          f"{res['params_m']:.1f}M", flush=True)
                if side_by_side and method in AUTHORS_AGENT and args.obs_type == "pixels":
                    ref = theirs(args, method, batch)
                    ref.update(method=method, round=rnd)
                    authors.append(ref)
                    print(f"theirs {method:>11} fp32 batch {batch:>4} round {rnd}: "
                          f"{ref['median_ms']:8.1f} ms/step (min {ref['min_ms']:.1f}) peak "
                          f"{ref['peak_rss_mb']:6.0f} MB", flush=True)

    def med(rows, key):
        return statistics.median(r[key] for r in rows)

    print()
    for batch in args.batch_sizes:
        for precision in dict.fromkeys(r["variant"] for r in results):
            mine = {m: [r for r in results if r["method"] == m and r["batch"] == batch
                        and r["variant"] == precision] for m in args.methods}
            if mine.get("srcp") and mine.get("hilp"):
                print(f"batch {batch} {precision}: SRCP/HILP time ratio "
                      f"{med(mine['srcp'], 'ms_median') / med(mine['hilp'], 'ms_median'):.2f} "
                      "(paper: 1.01)")
            for method, rows in mine.items():
                ref = [r for r in authors if r["method"] == method and r["batch"] == batch]
                if rows and ref:
                    a, b = med(ref, "median_ms"), med(rows, "ms_median")
                    print(f"batch {batch} {method} {precision}: authors' {a:.0f} ms / ours "
                          f"{b:.0f} ms = {a / b:.2f}x faster (same run, {len(rows)} round(s)); "
                          f"target >= 2x: {'met' if a / b >= 2 else 'NOT met'}")
    if args.roofline and results:
        print_roofline(args, results, authors)
    for r in results:
        if r.get("profile") and r["round"] == 0:
            print(f"\nOne {r['method']} step, batch {r['batch']}, {r['variant']}: top ops by "
                  f"self time\n{profile_table(r['profile'])}")
    from srcp_sb3.common.hardware import machine, machine_line

    if results:
        r = results[0]
        print(f"machine: {machine_line()}")
        print(f"device {r['device']}, torch threads {r['threads']}, channels-last "
              f"{r['channels_last']}, malloc tuned {r['malloc_tuned']}, "
              f"{args.steps} timed steps after {args.warmup} warm-up")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"machine": machine(), "ours": results, "authors": authors}, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
