"""The `srcp` command line (`python -m srcp_sb3` too)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path


def _cmd_envs(args: argparse.Namespace) -> int:
    import srcp_gym

    for eid in srcp_gym.all_env_ids():
        print(eid)
    return 0


def render_domain_grid(out: Path, frames_per_domain: int = 6, seed: int = 0,
                       quality: str = "default") -> Path:
    """Render a few frames of every domain under random actions into one PNG grid."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import srcp_gym

    domains = list(srcp_gym.DOMAINS)
    fig, axes = plt.subplots(len(domains), frames_per_domain,
                             figsize=(1.6 * frames_per_domain, 1.7 * len(domains)))
    for row, domain in enumerate(domains):
        env = srcp_gym.SRCPEnv(domain, render_quality=quality)
        env.action_space.seed(seed)
        env.reset(seed=seed)
        stride = 10
        for col in range(frames_per_domain):
            ax = axes[row, col]
            ax.imshow(env.render_frame())
            ax.set_xticks([])
            ax.set_yticks([])
            if col == 0:
                ax.set_ylabel(domain, fontsize=8)
            ax.set_title(f"t={col * stride}", fontsize=7)
            for _ in range(stride):
                env.step(env.action_space.sample())
        env.close()
    fig.suptitle("srcp_gym: 64x64 observations under random actions", fontsize=9)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(out)
    return out


def _cmd_demo(args: argparse.Namespace) -> int:
    out = Path(args.out)
    path = render_domain_grid(out / "domains.png", quality=args.render_quality)
    print(f"Wrote {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="srcp",
        description="SRCP: visual zero-shot RL. Environments, datasets, pretraining, evaluation.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    p = sub.add_parser("envs", help="list the registered Gymnasium ids")
    p.set_defaults(func=_cmd_envs)
    p = sub.add_parser("demo", help="the demo that `make demo` runs")
    p.add_argument("--out", default="demo_output", help="output folder (default: demo_output)")
    p.add_argument("--render-quality", default="default", choices=["default", "fast"])
    p.set_defaults(func=_cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
