"""`--config FILE` gives defaults; a flag given on the command line wins over its key (the
CLI help says so). Each case parses through `main` with the handler replaced, so nothing runs."""

import json

import pytest

from srcp_gym.datasets import cli as data_cli
from srcp_sb3.cli import analyze, build_parser, main, pretrain, saliency, sweep
from srcp_sb3.cli import eval as evaluate

# (handler's module, its name, argv, config, expected values): argv gives a flag for some of
# the config's keys (those win) and leaves others to the file (those apply).
CASES = {
    "pretrain int, bool, str": (
        pretrain, "run",
        ["pretrain", "--steps", "3", "--no-progress", "--precision", "bf16"],
        {"steps": 7, "batch-size": 64, "no_progress": False, "precision": "fp32"},
        {"steps": 3, "batch_size": 64, "no_progress": True, "precision": "bf16"}),
    "eval list, bool, int": (
        evaluate, "run",
        ["eval", "--run", "r", "--tasks", "walk", "run", "--stochastic", "--episodes", "2"],
        {"tasks": ["stand"], "deterministic": True, "episodes": 5, "rounds": 4},
        {"tasks": ["walk", "run"], "deterministic": False, "episodes": 2, "rounds": 4}),
    "analyze probe float, int, append": (
        analyze, "run_probe",
        ["analyze", "probe", "--run", "b", "--lr", "0.5", "--iterations", "3"],
        {"run": ["a"], "lr": 0.01, "iterations": 100, "val_fraction": 0.5},
        {"run": ["b"], "lr": 0.5, "iterations": 3, "val_fraction": 0.5}),
    "analyze value float list": (
        analyze, "run_value",
        ["analyze", "value", "--run", "r", "--task", "walk", "--noise-scales", "0.1", "0.3"],
        {"noise_scales": [0.0, 1.0], "episodes": 9},
        {"noise_scales": [0.1, 0.3], "episodes": 9}),
    "saliency repeated --run": (
        saliency, "run",
        ["saliency", "--run", "b", "--run", "c"],
        {"run": ["a"], "frames": 2},
        {"run": ["b", "c"], "frames": 2}),
    "sweep float, int": (
        sweep, "run",
        ["sweep", "s.toml", "--cpus-per-run", "2", "--retries", "1"],
        {"cpus_per_run": 0.5, "retries": 3, "gpus_per_run": 0.25},
        {"cpus_per_run": 2.0, "retries": 1, "gpus_per_run": 0.25}),
    "collect int, seed": (
        data_cli, "run_collect",
        ["collect", "--domain", "walker", "--episodes", "2", "--seed", "3"],
        {"episodes": 10, "seed": 1, "max_episode_steps": 20},
        {"episodes": 2, "seed": 3, "max_episode_steps": 20}),
}


@pytest.mark.parametrize("suffix", [".json", ".toml"])
@pytest.mark.parametrize("case", list(CASES))
def test_a_flag_wins_over_its_config_key(case, suffix, monkeypatch, tmp_path):
    module, handler, argv, config, expected = CASES[case]
    seen = []
    monkeypatch.setattr(module, handler, lambda args: seen.append(args) or 0)
    conf = tmp_path / f"c{suffix}"
    if suffix == ".json":
        conf.write_text(json.dumps(config))
    else:  # TOML has no null; these configs hold none
        conf.write_text("\n".join(f"{json.dumps(k)} = {json.dumps(v)}"
                                  for k, v in config.items()))
    assert main([*argv, "--config", str(conf)]) == 0
    got = {k: getattr(seen[0], k) for k in expected}
    assert got == expected


@pytest.mark.parametrize("argv, dest, expected", [
    (["saliency", "--run", "a", "--run", "b"], "run", ["a", "b"]),
    (["saliency", "--run", "a", "b"], "run", ["a", "b"]),
    (["analyze", "probe", "--run", "a", "--run", "b", "c"], "run", ["a", "b", "c"]),
    (["eval", "--run", "r", "--tasks", "stand", "--tasks", "walk"], "tasks", ["stand", "walk"]),
    (["eval", "--run", "r", "--tasks", "walk"], "tasks", ["walk"]),  # replaces the default
    (["eval", "--run", "r"], "tasks", ["all"]),
])
def test_a_repeated_flag_adds_its_values(argv, dest, expected):
    """`--run a --run b` once kept only b for `srcp saliency`: the comparison lost a run."""
    parser = build_parser()
    assert getattr(parser.parse_args(argv), dest) == expected
    assert getattr(parser.parse_args(argv), dest) == expected  # the default is not changed
