"""The stability study's screen and confirmation units end to end at tiny sizes: a
confirmation run of a screened variant continues the screen's own run (copied, not trained
again), a baseline's starts afresh, and both keep the curves the page reads."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

import results  # noqa: E402
import stability  # noqa: E402

from srcp_gym.datasets.collect import collect  # noqa: E402
from srcp_sb3.runs import RunConfig, model_steps  # noqa: E402


def test_a_confirmation_continues_the_screens_run_at_tiny_sizes(tmp_path, monkeypatch):
    data = tmp_path / "walker"
    collect("walker", "random_skill", 2, out=data, max_episode_steps=12, progress=False)
    real_args = stability.protocol_args

    def tiny_args(arm, steps):
        args = real_args(arm, steps)
        args.batch_size, args.checkpoint_every, args.max_episode_steps = 4, 2, 3
        args.eval_episodes, args.inference_transitions = 1, 20
        return args

    monkeypatch.setattr(results, "RESULTS", tmp_path / "results")
    monkeypatch.setattr(stability, "states_data", lambda work: data)
    monkeypatch.setattr(stability, "protocol_args", tiny_args)
    monkeypatch.setattr(stability, "SCREEN_STEPS", 2)
    work = tmp_path / "work"

    screened = stability.screen("std_floor", 0)(work)
    assert screened["settings"] == {"encoder_std_floor": 0.5}
    assert {"phi_value", "q"} == set(screened["final_scales"])

    continued = stability.confirm("std_floor", 0, 4)(work)
    folder = work / "stability" / "confirm" / "std_floor_s0"
    assert continued["started_from_screen_run"] and continued["steps"] == 4
    assert model_steps(folder / "model.zip") == 4
    assert RunConfig.load(folder).hyperparameters == {"phi_targets_in_loss": False,
                                                       "encoder_std_floor": 0.5}
    assert continued["loss_curve"]["step"][-1] == 4.0  # the screen's 2 steps, then 2 more

    fresh = stability.confirm("hilp", 0, 4)(work)
    assert not fresh["started_from_screen_run"] and fresh["method"] == "hilp"
    assert set(fresh["returns"]) == {"stand", "walk", "run", "flip"}

    random = stability.random_actions(0)(work)  # the same protocol's random-action level
    assert random["arm"] == "random" and random["eval_episodes"] == 1
    assert {t: len(e) for t, e in random["episodes"].items()} == {
        "stand": 1, "walk": 1, "run": 1, "flip": 1}
    assert random == stability.random_actions(0)(work)  # seeded: the same returns again

    import campaign  # every other preset of the paper's tables: the same protocol and data

    preset = campaign.preset_unit("sf_lap", 1).run(work)
    assert (preset["method"], preset["seed"]) == ("sf_lap", 1)
    assert RunConfig.load(work / "methods" / "runs" / "sf_lap_s1").method == "sf_lap"
    assert set(preset["returns"]) == {"stand", "walk", "run", "flip"}


def test_the_pixel_diagnosis_also_diagnoses_the_variants_that_act_on_the_collapse():
    """On pixels the encoding's spread collapses ~100×: the variants that standardise φ's
    input or hold the spread are diagnosed there beside SRCP and w/o SE, each its setting."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "sb3"))
    import campaign
    from fakes import tiny_state_dataset

    names = [u.name for u in stability.units(campaign.Unit) if u.name.startswith("diagnose_")]
    assert names == ["diagnose_states_srcp_s0", "diagnose_states_srcp_no_se_s0",
                     "diagnose_pixels_srcp_s0", "diagnose_pixels_srcp_no_se_s0",
                     "diagnose_pixels_phi_input_norm_s0", "diagnose_pixels_std_floor_s0"]
    norm = stability.build("states", "phi_input_norm", tiny_state_dataset(), 0)
    assert norm.policy.representation.features.input_norm
    floor = stability.build("states", "std_floor", tiny_state_dataset(), 0)
    assert floor.policy.objective.config.encoder_std_floor == 0.5
    plain = stability.build("states", "srcp", tiny_state_dataset(), 0)
    assert plain.policy.objective.config.encoder_std_floor == 0.0
