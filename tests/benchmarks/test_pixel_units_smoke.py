"""The pixel curve and table units of the campaign, end to end at tiny sizes: a curve unit
keeps its model at its budget, the table's seed 0 evaluates that model clean and under
color_hard without training (or, where it is not kept, trains its own run), and another
seed trains its own run."""

import dataclasses
import functools
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

import campaign  # noqa: E402
import results  # noqa: E402

import srcp_sb3.runs  # noqa: E402
from srcp_sb3.cli import main  # noqa: E402

TINY = {"repr_dim": 16, "encoder_hidden_dim": 16, "icm_hidden_dim": 16, "sf_hidden_dim": 16,
        "sf_embed_dim": 16, "phi_hidden_dim": 16, "backward_hidden_dim": 16,
        "actor_hidden_dim": 16, "actor_embed_dim": 16, "t_dim": 8}


def test_a_curve_unit_and_the_tables_units_run_at_tiny_sizes(tmp_path, monkeypatch):
    data = tmp_path / "walker"
    assert main(["collect", "--domain", "walker", "--agent", "random_skill", "--episodes",
                 "2", "--max-episode-steps", "12", "--out", str(data), "--workers", "0",
                 "--no-progress"]) == 0
    real_config = campaign._curve_config

    def tiny_config(dataset, method, seed, steps):
        return dataclasses.replace(real_config(dataset, method, seed, steps), batch_size=4,
                                   checkpoint_every=2, policy_kwargs=TINY, precision="fp32",
                                   hyperparameters={"z_dim": 4})

    monkeypatch.setattr(results, "RESULTS", tmp_path / "results")
    monkeypatch.setattr(campaign, "_rnd_pixels", lambda work: data)
    monkeypatch.setattr(campaign, "_curve_config", tiny_config)
    monkeypatch.setattr(srcp_sb3.runs, "evaluate_run", functools.partial(
        srcp_sb3.runs.evaluate_run, max_episode_steps=3, n_inference=20))
    work = tmp_path / "work"

    curve = campaign.pixel_curve("srcp", 0, 2, None).run(work)
    folder = work / "pixel_curves" / "runs" / "srcp_s0"
    assert curve["steps"] == 2 and set(curve["returns"]) == {"stand", "walk", "run", "flip"}
    kept = campaign.budget_model(folder, 2)
    assert kept.read_bytes() == (folder / "model.zip").read_bytes()
    assert all(len(v) == campaign.CURVE_EPISODES for v in curve["episodes"].values())

    # A record evaluated with fewer episodes than the protocol's is run again, from the
    # model kept at its budget, without training; it keeps the seconds that trained it.
    results.write_unit("pixel_curves", "srcp_s0_2",
                       {**curve, "eval_episodes": 5, "train_seconds_this_unit": 12.5})
    unit = campaign.pixel_curve("srcp", 0, 2, None)
    assert not unit.done
    real_pretrain = srcp_sb3.runs.pretrain

    def no_training(*args, **kwargs):
        raise AssertionError("the kept model was trained again")

    monkeypatch.setattr(srcp_sb3.runs, "pretrain", no_training)
    again = unit.run(work)
    monkeypatch.setattr(srcp_sb3.runs, "pretrain", real_pretrain)
    assert again["train_seconds_this_unit"] == 12.5 and again["evaluated_again"]
    assert not curve["evaluated_again"]
    assert all(len(v) == campaign.CURVE_EPISODES for v in again["episodes"].values())
    results.write_unit("pixel_curves", "srcp_s0_2", again)
    assert unit.done
    # Its time is an evaluation's: it does not set the ETA of the units that train.
    assert campaign.pixel_curve("srcp", 0, 2, None).kind == "pixel_curves/evaluated_again"

    first = campaign.pixel_table("srcp", 0, 2, None).run(work)
    assert first["from_curve_run"] and first["train_seconds_this_unit"] == 0.0
    assert set(first["returns"]) == set(campaign.TABLE_EVALUATIONS)
    evals = [json.loads(p.read_text()) for p in (folder / "eval").glob("*.json")]
    assert any(e.get("settings", {}).get("distraction") == "color_hard" for e in evals)

    # On a machine without the curve's kept model, seed 0 trains its own run, and says so.
    kept.rename(kept.with_suffix(".elsewhere"))
    own = campaign.pixel_table("srcp", 0, 2, None).run(work)
    kept.with_suffix(".elsewhere").rename(kept)
    assert not own["from_curve_run"] and own["train_seconds_this_unit"] > 0
    assert (work / "pixel_table" / "runs" / "srcp_s0" / "model.zip").exists()

    other = campaign.pixel_table("srcp", 1, 2, None).run(work)
    assert not other["from_curve_run"] and other["train_seconds_this_unit"] > 0
    run = work / "pixel_table" / "runs" / "srcp_s1"
    assert json.loads((run / "config.json").read_text())["seed"] == 1
    assert set(other["episodes"]["color_hard"]) == {"stand", "walk", "run", "flip"}
