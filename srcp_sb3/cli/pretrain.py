"""``srcp pretrain``: offline pretraining of a method, with checkpoints and ``--resume``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from srcp_gym.datasets.cli import SEED_HELP, non_negative_int

from ..constants import DEFAULT_INFERENCE_TRANSITIONS, DEFAULT_PRECISION, PRECISION_CHOICES
from ..srcp.presets import DOMAIN_PRESETS, METHODS  # a leaf: `..methods` would load torch


def json_object(text: str) -> dict:
    """argparse type: a JSON object (dict), with the reason when it is not one."""
    try:
        value = json.loads(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not valid JSON ({exc}): {text!r}") from exc
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"must be a JSON object like '{{\"key\": 1}}', "
                                         f"got {text!r}")
    return value


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("pretrain", help="pretrain a method on a reward-free dataset",
                              description="Offline pretraining with checkpoints every K steps; "
                              "--resume continues from the last one with the same result as an "
                              "uninterrupted run.")
    p.add_argument("--domain", default="walker")
    p.add_argument("--dataset", default="rnd", help="dataset name under the root, or a path")
    p.add_argument("--root", default=None, help="dataset root (default $SRCP_DATA)")
    p.add_argument("--pixels-dir", default=None,
                   help="where the dataset's frames and caches are (default: beside its buffer; "
                   "as given to `srcp render --pixels-dir`)")
    p.add_argument("--method", default="srcp", choices=sorted(METHODS))
    p.add_argument("--steps", type=int, default=500_000, help="gradient steps (paper: 500k)")
    p.add_argument("--batch-size", type=int, default=512)
    p.add_argument("--seed", type=non_negative_int, default=0, help=SEED_HELP)
    p.add_argument("--obs-type", default="pixels", choices=["pixels", "states"])
    p.add_argument("--render-quality", default="default", choices=["default", "fast"],
                   help="render look of the dataset's frames (default: %(default)s)")
    p.add_argument("--domain-preset", default=None, choices=sorted(DOMAIN_PRESETS),
                   help="per-domain settings: hilp_authors = the HILP authors' γ_h 0.98 on "
                   "cheetah/quadruped/jaco and Q-only ψ on quadruped/jaco (docs/fidelity.md)")
    p.add_argument("--checkpoint-every", type=int, default=10_000)
    p.add_argument("--eval-every", type=int, default=0,
                   help="zero-shot evaluation every K steps, logged as eval/<task> (0: off)")
    p.add_argument("--eval-episodes", type=int, default=1, help="episodes per task (--eval-every)")
    p.add_argument("--eval-inference", type=int, default=DEFAULT_INFERENCE_TRANSITIONS,
                   help="labelled transitions for skill inference (--eval-every)")
    p.add_argument("--device", default="auto")
    p.add_argument("--precision", default=DEFAULT_PRECISION, choices=list(PRECISION_CHOICES),
                   help="mixed precision: bf16 (CPUs with AVX512-BF16/AMX, GPUs; emulated "
                   "and many times slower elsewhere), fp16 (CUDA, gradient scaler), or auto "
                   "(bf16 where native, else fp32); losses, norms and linear algebra stay fp32")
    p.add_argument("--compile", action="store_true",
                   help="torch.compile the networks (for CUDA; on CPU it did not pay)")
    p.add_argument("--policy-kwargs", type=json_object, default=None,
                   help="JSON dict of network sizes, e.g. '{\"sf_hidden_dim\": 256}'")
    p.add_argument("--hyperparameters", type=json_object, default=None,
                   help="JSON dict of SRCP constructor arguments, e.g. '{\"sf_discount\": 0.99}'")
    p.add_argument("--out", default=None, help="run folder (default runs/<method>_<domain>_...)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--verbose", type=int, default=1)
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)
    return p


def run_config(args: argparse.Namespace):
    """The `RunConfig` of parsed ``srcp pretrain`` flags."""
    from ..runs import RunConfig

    return RunConfig(
        domain=args.domain, dataset=args.dataset, method=args.method, steps=args.steps,
        seed=args.seed, obs_type=args.obs_type, batch_size=args.batch_size,
        checkpoint_every=args.checkpoint_every, eval_every=args.eval_every,
        eval_episodes=args.eval_episodes, eval_inference=args.eval_inference,
        render_quality=args.render_quality, domain_preset=args.domain_preset,
        precision=args.precision, compile=args.compile,
        dataset_root=args.root, pixels_dir=args.pixels_dir, device=args.device,
        policy_kwargs=args.policy_kwargs or {},
        hyperparameters=args.hyperparameters or {})


def run(args: argparse.Namespace) -> int:
    from ..runs import pretrain

    cfg = run_config(args)
    out = Path(args.out or f"runs/{cfg.method}_{cfg.domain}_{Path(cfg.dataset).name}_s{cfg.seed}")
    pretrain(cfg, out, resume=args.resume, progress_bar=not args.no_progress,
             verbose=args.verbose)
    made = [name for name in ("model.zip", "checkpoints/", "progress.csv") if (out / name).exists()]
    print(f"Run saved in {out} ({', '.join(made)}).")
    return 0
