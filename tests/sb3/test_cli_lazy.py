"""`srcp --help` and every subcommand's `--help` answer without loading torch, SB3 or
dm_control/MuJoCo (issue 38)."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import pytest

from srcp_sb3.cli import build_parser

HEAVY = ("torch", "stable_baselines3", "dm_control", "mujoco")

# Runs the CLI as the console script does, in a fresh interpreter, then reports what it loaded.
_PROBE = """
import json, sys
from srcp_sb3.cli import main
sys.argv = ["srcp", *json.loads(sys.argv[1])]
try:
    code = main()
except SystemExit as exc:
    code = exc.code
print(json.dumps({"code": code, "loaded": [m for m in HEAVY if m in sys.modules]}))
""".replace("HEAVY", repr(HEAVY))


def _commands(parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()):
    """Every command path below ``parser`` (``("analyze", "probe")`` for an analysis)."""
    for action in parser._actions:  # argparse has no public list of subparsers
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield (*prefix, name)
                yield from _commands(sub, (*prefix, name))


COMMANDS = sorted(_commands(build_parser()))


def _help(args: tuple[str, ...]) -> dict:
    out = subprocess.run([sys.executable, "-c", _PROBE, json.dumps([*args, "--help"])],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_the_parser_lists_the_commands():
    assert {"pretrain", "eval", "collect", "analyze", ("analyze", "probe")} <= \
        {c[0] if len(c) == 1 else c for c in COMMANDS}


@pytest.mark.parametrize("args", [(), *COMMANDS], ids=lambda c: " ".join(c) or "srcp")
def test_help_loads_no_torch_or_dm_control(args):
    result = _help(args)
    assert result["code"] == 0
    assert result["loaded"] == [], f"srcp {' '.join(args)} --help imported {result['loaded']}"


def _fresh_python(code: str) -> None:
    """Run ``code`` in a fresh interpreter (nothing imported yet); it must succeed."""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr


def test_the_package_names_stay_importable():
    code = ("import sys, srcp_sb3; assert 'torch' not in sys.modules; "
            "assert {'SRCP', 'FB', 'HILP', 'SRCPFB', 'METHODS'} <= set(dir(srcp_sb3)); "
            "from srcp_sb3 import SRCP, FB, METHODS; import srcp_sb3.srcp as s; "
            "assert srcp_sb3.SRCP is SRCP is s.SRCP and FB.__name__ == 'FB' and METHODS; "
            "assert set(srcp_sb3.__all__) <= set(dir(srcp_sb3)); "
            "assert set(s.__all__) <= set(dir(s)) and s.ACTORS and s.CnnPolicy; "
            "import pytest; pytest.raises(AttributeError, getattr, srcp_sb3, 'nope')")
    _fresh_python(code)


def test_a_name_shared_with_its_submodule_stays_the_function_after_that_import():
    """``srcp_gym.datasets.collect`` is the function even once ``collect.py`` itself was
    imported (which binds the module to the package): a benchmark that imported it first
    turned every later ``from srcp_gym.datasets import collect`` into a module."""
    code = ("import srcp_gym.datasets.collect\n"
            "from srcp_gym.datasets import collect, CollectReport\n"
            "from srcp_gym.datasets.collect import collect as direct\n"
            "assert callable(collect) and collect is direct, collect\n"
            "assert CollectReport.__module__ == 'srcp_gym.datasets.collect'\n"
            "import sys; assert type(sys.modules['srcp_gym.datasets.collect']).__name__ "
            "== 'module'\n")
    _fresh_python(code)
