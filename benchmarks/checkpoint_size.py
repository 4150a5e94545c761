"""Size and time of `collect_online`'s checkpoints (the replay buffer's share above all).

    python benchmarks/checkpoint_size.py --steps 20000 --checkpoints 4

Collects ``--steps`` walker steps with RND into a buffer of as many transitions (random
warm-up actions only, so no updates and the run is quick), checkpointing ``--checkpoints``
times, and prints each checkpoint's time and the bytes it wrote, then the time a resume
takes to restore the replay buffer (the rest of a resume, building the agent, is the same).
It measures whatever ``save_checkpoint`` this tree has, so running it on an older commit (a
``git worktree`` on ``PYTHONPATH``) gives the numbers before a change.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from srcp_sb3.common.hardware import machine, machine_line
from srcp_sb3.exploration import collect as online

#: what a checkpoint writes besides the replay buffer
NOT_REPLAY = ("model.zip", "rng.pkl", online.POINTER)


def _files(root: Path) -> dict[str, int]:
    return {str(p): p.stat().st_size for p in root.rglob("*") if p.is_file()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=20_000, help="env steps = buffer size")
    ap.add_argument("--checkpoints", type=int, default=4)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()

    timings: list[dict[str, float]] = []
    save = online.save_checkpoint

    def timed_save(model, directory, *rest, **kw):
        before = _files(directory) if directory.exists() else {}
        t0 = time.perf_counter()
        out = save(model, directory, *rest, **kw)
        seconds = time.perf_counter() - t0
        new = {p: n for p, n in _files(directory).items() if before.get(p) != n}
        timings.append({"step": int(model.num_timesteps), "seconds": seconds,
                        "bytes": sum(new.values()),
                        "replay_bytes": sum(n for p, n in new.items()
                                            if Path(p).name not in NOT_REPLAY)})
        return out

    online.save_checkpoint = timed_save
    restore: list[float] = []
    # The incremental restore where this tree has it, else SB3's whole-buffer unpickling.
    owner, name = (online, "load_checkpoint_buffer") \
        if hasattr(online, "load_checkpoint_buffer") else (OffPolicyAlgorithm, "load_replay_buffer")
    load = getattr(owner, name)

    def timed_load(*a, **kw):
        t0 = time.perf_counter()
        load(*a, **kw)
        restore.append(time.perf_counter() - t0)

    setattr(owner, name, timed_load)
    kw = dict(progress=False, checkpoint_every=args.steps // args.checkpoints,
              agent_options={"buffer_size": args.steps, "learning_starts": args.steps + 1,
                             "hidden_dim": 256, "device": "cpu"})
    with tempfile.TemporaryDirectory() as out:
        online.collect_online("walker", "rnd", args.steps, out=out, **kw)
        online.collect_online("walker", "rnd", args.steps, out=out, **kw)  # resume: restore only
    resume = restore[-1]
    result = {"steps": args.steps, "buffer_size": args.steps, "checkpoints": timings,
              "resume_seconds": resume, "machine": machine()}
    mib = 2.0 ** 20
    print(f"walker, RND, {args.steps} transitions in a buffer of {args.steps}:")
    for t in timings:
        print(f"  checkpoint at {t['step']:>7}: {t['seconds']:.3f} s, wrote "
              f"{t['bytes'] / mib:.2f} MiB, of which replay buffer {t['replay_bytes'] / mib:.3f}"
              " MiB")
    print(f"  resume: the replay buffer restored in {resume:.3f} s")
    print(f"machine: {machine_line(result['machine'])}")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
