"""Times the SRCP authors' own ``agent.update`` at their full sizes, for ``train_step.py``.

Run with the authors' python (their venv, see README.md), never ours::

    $SRCP_AUTHORS_PYTHON benchmarks/twin/authors_speed.py --agent srcp --batch 64 \\
        --steps 3 --warmup 1 --threads 2 [--flops]

Prints one ``RESULT {json}`` line: median and min ms per update, peak RSS, and with
``--flops`` the FLOPs of one update counted by ``benchmarks/flops.py``, the rule our side
uses. The batch is synthetic uint8 pixels (B, 9, 64, 64) and walker-sized actions, fed
through their ``EpisodeBatch`` as their replay buffer would.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))  # benchmarks/: flops.py
sys.path.insert(0, HERE)  # authors_worker.py

OBS_SHAPE, ACTION_DIM = (9, 64, 64), 6  # walker pixels


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--agent", choices=["srcp", "hilp", "fb"], required=True)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--flops", action="store_true")
    args = ap.parse_args()

    import authors_worker

    authors_worker._authors_path()
    import numpy as np
    import torch

    torch.set_num_threads(args.threads)
    job = {"agent": args.agent, "obs_type": "pixels", "obs_shape": OBS_SHAPE,
           "action_dim": ACTION_DIM, "sizes": {}, "batch_size": args.batch}
    with tempfile.TemporaryDirectory() as scratch:
        os.chdir(scratch)  # their SRCPAgent makes "<domain>_<obs>_pretrain/..." folders here
        agent, _ = authors_worker.build_agent(job)
        from url_benchmark.in_memory_replay_buffer import EpisodeBatch

        rng = np.random.default_rng(0)
        b = args.batch

        def frames():
            return rng.integers(0, 256, (b, *OBS_SHAPE), dtype=np.uint8)

        class Loader:
            def sample(self, batch_size: int, **kwargs):
                return EpisodeBatch(obs=frames(), next_obs=frames(), future_obs=frames(),
                                    action=rng.uniform(-1, 1, (b, ACTION_DIM)).astype(np.float32),
                                    reward=np.zeros((b, 1), np.float32),
                                    discount=np.full((b, 1), 0.98, np.float32), meta={})

        times = []
        for i in range(args.warmup + args.steps):
            t = time.perf_counter()
            agent.update(Loader(), i + 1)
            if i >= args.warmup:
                times.append(1000 * (time.perf_counter() - t))
        flops = None
        if args.flops:
            from flops import CountFlops

            with CountFlops() as counter:
                agent.update(Loader(), args.warmup + args.steps + 1)
            flops = float(counter.total)
    print("RESULT " + json.dumps({
        "agent": args.agent, "batch": b, "median_ms": statistics.median(times),
        "min_ms": min(times), "threads": torch.get_num_threads(),
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "gflop_per_step": None if flops is None else flops / 1e9}))


if __name__ == "__main__":
    main()
