"""`srcp analyze {probe,value,budget}`: pure parts on small inputs, and end to end on a
tiny state run."""

import json

import numpy as np
import pytest
import torch
from test_cli import collect_args, pretrain_args

from srcp_sb3.analysis.budget import budget_table
from srcp_sb3.analysis.probe import fit_linear_probe, split_episodes
from srcp_sb3.analysis.value import spearman
from srcp_sb3.cli import main


def test_split_by_episode_is_disjoint_and_complete():
    train, val = split_episodes(10, val_fraction=0.3, seed=1)
    assert set(train).isdisjoint(val)
    assert sorted([*train, *val]) == list(range(10))
    assert len(val) == 3
    train, val = split_episodes(2, val_fraction=0.9)  # one episode stays on each side
    assert len(train) == len(val) == 1
    with pytest.raises(ValueError, match="at least 2"):
        split_episodes(1)


def test_probe_recovers_a_known_linear_map():
    g = torch.Generator().manual_seed(0)
    a, b = torch.randn(6, 3, generator=g), torch.randn(3, generator=g)
    x_tr, x_va = torch.randn(200, 6, generator=g), torch.randn(50, 6, generator=g)
    curve = fit_linear_probe(x_tr, x_tr @ a + b, x_va, x_va @ a + b, iterations=400,
                             lr=0.05, eval_every=50)
    assert curve["final_val_mse"] < 1e-4
    assert curve["val_mse"][0] > 100 * curve["final_val_mse"]  # it did learn
    assert curve["iterations"] == [0, 50, 100, 150, 200, 250, 300, 350, 400]
    # Unrelated targets: the held-out error stays near 1, "predicting the mean".
    noise = fit_linear_probe(x_tr, torch.randn(200, 2, generator=g), x_va,
                             torch.randn(50, 2, generator=g), iterations=200, lr=0.05)
    assert noise["final_val_mse"] > 0.8


def test_spearman_of_monotone_sequences():
    x = np.arange(10.0)
    assert spearman(x, x ** 3) == pytest.approx(1.0)
    assert spearman(x, -np.exp(x)) == pytest.approx(-1.0)
    assert np.isnan(spearman(x, np.ones(10)))  # nothing to rank


def test_budget_table_orders_budgets():
    table = budget_table({1000: {"stand": [1.0, 3.0]}, 100: {"stand": [0.0], "walk": [5.0]}})
    assert table["stand"] == {"budgets": [100, 1000], "mean": [0.0, 2.0], "std": [0.0, 1.0],
                              "n": [1, 2]}
    assert table["walk"]["budgets"] == [100]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("analysis")
    data, run = root / "walker", root / "run"
    assert main(collect_args("walker", data, episodes=4, steps=30)) == 0
    assert main(pretrain_args(data, run, 2)) == 0
    return run


def test_analyze_probe_cli(tiny_run, tmp_path, capsys):
    fig = tmp_path / "probe.png"
    assert main(["analyze", "probe", "--run", str(tiny_run), "--run", str(tiny_run),
                 "--iterations", "30", "--frames-per-episode", "10", "--out", str(fig)]) == 0
    assert fig.stat().st_size > 0
    result = json.loads((tiny_run / "analysis" / "probe.json").read_text())
    assert set(result["train_episodes"]).isdisjoint(result["val_episodes"])
    assert len(result["train_episodes"]) + len(result["val_episodes"]) == 4
    assert len(result["val_mse"]) == len(result["iterations"]) == 4  # 0, 10, 20, 30
    assert result["physics_dim"] > 0 and np.isfinite(result["final_val_mse"])
    assert (tiny_run / "analysis" / "probe.png").exists()
    assert "validation MSE" in capsys.readouterr().out


def test_analyze_value_cli(tiny_run, capsys):
    assert main(["analyze", "value", "--run", str(tiny_run), "--task", "stand",
                 "--noise-scales", "0", "0.5", "--episodes", "2", "--random-episodes", "2",
                 "--max-episode-steps", "8", "--inference-transitions", "50"]) == 0
    result = json.loads((tiny_run / "analysis" / "value_stand.json").read_text())
    assert len(result["trajectories"]) == 6
    assert {t["source"] for t in result["trajectories"]} == {"noise 0", "noise 0.5", "random"}
    assert all(t["length"] == 8 for t in result["trajectories"])
    assert all(np.isfinite(t["pred_reward"]) and np.isfinite(t["pred_value"])
               for t in result["trajectories"])
    assert (tiny_run / "analysis" / "value_stand.png").exists()
    assert "Spearman" in capsys.readouterr().out
    assert main(["analyze", "value", "--run", str(tiny_run), "--task", "nope"]) == 1
    assert "Unknown task" in capsys.readouterr().err


def test_a_rollout_follows_its_seed(tiny_run):
    """SRCP's rollouts drew torch's global stream: on one loaded model, the same seed gave
    another trajectory once anything else had drawn from it."""
    from srcp_sb3.analysis.value import rollout
    from srcp_sb3.runs import RunConfig, load_run_model, make_eval_env

    _, model = load_run_model(tiny_run)
    assert not model.eval_deterministic  # SRCP samples its actions
    env = make_eval_env(RunConfig.load(tiny_run), "stand")
    z = np.ones(model.z_dim)

    def actions(seed):
        torch.rand(3)  # whatever else the process draws
        return rollout(model, env, z, seed=seed, max_steps=10)["action"]

    assert np.array_equal(actions(1), actions(1))
    assert not np.array_equal(actions(1), actions(2))


def test_analyze_budget_cli(tiny_run, capsys):
    assert main(["analyze", "budget", "--run", str(tiny_run), "--budgets", "20", "60",
                 "--tasks", "stand", "--episodes", "1", "--rounds", "1",
                 "--max-episode-steps", "5", "--no-progress"]) == 0
    result = json.loads((tiny_run / "analysis" / "budget.json").read_text())
    assert result["budgets"] == [20, 60]
    assert result["tasks"]["stand"]["budgets"] == [20, 60]
    assert len(result["eval_files"]) == 2
    assert (tiny_run / "analysis" / "budget.png").exists()
    assert main(["analyze", "budget", "--run", str(tiny_run), "--budgets", "0"]) == 1
    assert "positive" in capsys.readouterr().err


def test_analyze_value_fb_has_no_predicted_reward(tiny_run, tmp_path, capsys):
    """FB has no reward features φ: the value is still correlated, the reward is skipped."""
    from srcp_sb3.runs import RunConfig

    run = tmp_path / "fb"
    data = RunConfig.load(tiny_run).dataset
    assert main(pretrain_args(data, run, 1, "--method", "fb")) == 0
    assert main(["analyze", "value", "--run", str(run), "--task", "stand",
                 "--noise-scales", "0", "--episodes", "2", "--random-episodes", "1",
                 "--max-episode-steps", "5", "--inference-transitions", "50"]) == 0
    result = json.loads((run / "analysis" / "value_stand.json").read_text())
    assert result["features"] == "fb" and result["spearman_reward"] is None
    assert all(t["pred_reward"] is None for t in result["trajectories"])
    assert "successor-feature" in result["note"]
    assert (run / "analysis" / "value_stand.png").exists()
    assert "n/a" in capsys.readouterr().out


def test_report_includes_the_analyses(tiny_run, tmp_path):
    assert main(["analyze", "probe", "--run", str(tiny_run), "--iterations", "10",
                 "--frames-per-episode", "5"]) == 0
    assert main(["analyze", "value", "--run", str(tiny_run), "--task", "stand",
                 "--noise-scales", "0", "--episodes", "2", "--random-episodes", "1",
                 "--max-episode-steps", "5", "--inference-transitions", "50"]) == 0
    assert main(["analyze", "budget", "--run", str(tiny_run), "--budgets", "20", "--tasks",
                 "stand", "--episodes", "1", "--rounds", "1", "--max-episode-steps", "5",
                 "--no-progress"]) == 0
    assert main(["eval", "--run", str(tiny_run), "--tasks", "stand", "--episodes", "1",
                 "--max-episode-steps", "5", "--inference-transitions", "50",
                 "--no-progress"]) == 0
    assert main(["report", str(tiny_run), "--out", str(tmp_path / "rep")]) == 0
    text = (tmp_path / "rep" / "report.md").read_text()
    for heading in ("## Linear probe of the encoder", "## Value and return",
                    "## Inference budget"):
        assert heading in text
    assert (tmp_path / "rep" / "probe.png").exists()
    assert f"value_stand_{tiny_run.name}.png" in text
    assert (tmp_path / "rep" / f"budget_{tiny_run.name}.png").exists()


def test_the_probe_split_and_init_follow_their_seed():
    splits = {s: split_episodes(10, val_fraction=0.3, seed=s) for s in range(4)}
    for s, (train, val) in splits.items():
        again = split_episodes(10, val_fraction=0.3, seed=s)
        assert np.array_equal(again[0], train) and np.array_equal(again[1], val)
    assert len({tuple(val) for _, val in splits.values()}) > 1
    g = torch.Generator().manual_seed(0)
    x, y = torch.randn(40, 5, generator=g), torch.randn(40, 2, generator=g)

    def first_mse(seed):
        return fit_linear_probe(x, y, x, y, iterations=1, eval_every=1, seed=seed)["val_mse"][0]

    assert first_mse(3) == first_mse(3) != first_mse(4)
