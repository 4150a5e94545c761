"""Milliseconds per SRCP gradient step on pixels, against the same agent as HILP.

Each (method, batch size) runs in its own subprocess so the reported peak memory is
that configuration's own. The networks are the authors' full-size ones (DESIGN §4);
batches come from a synthetic in-memory uint8 dataset, so the time is the update
itself plus a cheap index gather.

    python benchmarks/train_step.py                      # SRCP and HILP at batch 64 and 256
    python benchmarks/train_step.py --batch-sizes 64 --steps 3 --warmup 1   # quick
    python benchmarks/train_step.py --methods srcp hilp hilp_trunk --device cuda
    python benchmarks/train_step.py --tune-malloc    # glibc keeps freed memory (see below)
    python benchmarks/train_step.py --precision fp32 bf16   # mixed precision side by side
    python benchmarks/train_step.py --compile --device cuda  # each precision also compiled
    python benchmarks/train_step.py --threads 2 --rounds 2 \
        --authors-python ~/.cache/authors_bench/venv/bin/python \
        --authors-src ~/.cache/authors_bench/src          # the authors' agents beside ours

Speed-ups against the authors' code are only printed from the same run: with
``--authors-python`` and ``--authors-src`` (set up as ``../shared/authors_bench/README.md``
says) the authors' own agent runs through ``../shared/authors_bench/bench.py`` at the same
batch and thread count, alternating with ours for ``--rounds`` rounds, and the ratio of the
medians of that run is printed.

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
DEFAULT_AUTHORS_BENCH = os.path.join(HERE, "..", "..", "shared", "authors_bench", "bench.py")
#: Our methods that the authors' bench.py has an agent for.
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


def run_single(method: str, batch: int, steps: int, warmup: int, device: str,
               channels_last: bool | None, threads: int | None, precision: str = "fp32",
               obs_type: str = "pixels", compile: bool = False) -> dict:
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
    return {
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
    if args.threads:
        cmd += ["--threads", str(args.threads)]
    if args.channels_first:
        cmd.append("--channels-first")
    return _result(cmd, {**os.environ, **MALLOC_ENV} if args.tune_malloc else None)


def theirs(args, method: str, batch: int) -> dict:
    """The authors' agent through ../shared/authors_bench/bench.py (same batch, threads)."""
    cmd = [args.authors_python, args.authors_bench, "--worker", "--agent",
           AUTHORS_AGENT[method], "--batch", str(batch), "--steps", str(args.steps),
           "--warmup", str(args.warmup), "--threads", str(args.threads or 2)]
    res = _result(cmd, {**os.environ, "AUTHORS_SRC": os.path.expanduser(args.authors_src)})
    if res.get("skipped") or "median_ms" not in res:
        print(f"theirs {method} batch {batch}: not timed ({res.get('skipped')})", flush=True)
        return None
    return res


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
    ap.add_argument("--authors-python", default=None,
                    help="python of the authors' benchmark venv (../shared/authors_bench)")
    ap.add_argument("--authors-src", default=None, help="the authors' srcp_zsrl/ copy")
    ap.add_argument("--authors-bench", default=DEFAULT_AUTHORS_BENCH,
                    help="path of shared/authors_bench/bench.py")
    ap.add_argument("--json", help="also write the results to this file")
    ap.add_argument("--single", nargs=2, metavar=("METHOD", "BATCH"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)

    if args.single:
        res = run_single(args.single[0], int(args.single[1]), args.steps, args.warmup,
                         args.device, False if args.channels_first else None, args.threads,
                         args.precision[0], args.obs_type, args.compile)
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
                    if ref is None:
                        continue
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
                          f"{b:.0f} ms = {a / b:.2f}x faster (same run, {len(rows)} round(s))")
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
