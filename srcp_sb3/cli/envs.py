"""``srcp envs``: the registered Gymnasium ids."""

from __future__ import annotations

import argparse


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("envs", help="list the registered Gymnasium ids")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    import srcp_gym

    for eid in srcp_gym.all_env_ids():
        print(eid)
    return 0
