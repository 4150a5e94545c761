"""Property-based input tests over the public surfaces: whatever a user passes, the answer is
either a working object or one clear line (ValueError / SystemExit), never a traceback from
deep inside and never files left behind. Each property draws a bounded number of examples
so the suite stays within minutes."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
from fakes import TINY_ALGO, TINY_POLICY, make_env

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, example, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import srcp_gym  # noqa: E402,F401
from srcp_sb3 import SRCP  # noqa: E402
from srcp_sb3.cli import main  # noqa: E402
from srcp_sb3.runs import RunConfig  # noqa: E402

# Seeded or not by the profile (tests/conftest.py): seeded in `make test`.
BOUNDED = settings(max_examples=25, deadline=None,
                   suppress_health_check=[HealthCheck.function_scoped_fixture,
                                          HealthCheck.too_slow])
ODD_NUMBERS = st.one_of(st.integers(-5, 300), st.floats(allow_nan=True, allow_infinity=True),
                        st.text(max_size=4), st.none(), st.booleans())


def one_line(exc: BaseException) -> bool:
    return "\n" not in str(exc).strip()


@BOUNDED
@given(frame_stack=ODD_NUMBERS, image_size=ODD_NUMBERS, action_repeat=ODD_NUMBERS,
       max_episode_steps=ODD_NUMBERS)
def test_env_options_build_an_env_or_say_what_is_wrong(frame_stack, image_size, action_repeat,
                                                        max_episode_steps):
    kwargs = dict(frame_stack=frame_stack, image_size=image_size, action_repeat=action_repeat,
                  max_episode_steps=max_episode_steps)
    try:
        env = srcp_gym.SRCPEnv("point_mass_maze", obs_type="states", **kwargs)
    except (ValueError, TypeError) as exc:
        assert one_line(exc), exc
        return
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.close()


@pytest.fixture(scope="module")
def state_model():
    return SRCP("MlpPolicy", make_env(), seed=0, policy_kwargs=dict(TINY_POLICY), **TINY_ALGO)


ARRAYS = st.one_of(
    st.builds(lambda shape, fill: np.full(shape, fill),
              st.lists(st.integers(0, 9), min_size=0, max_size=3).map(tuple),
              st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-3, 3))),
    st.lists(st.floats(allow_nan=True), max_size=10), st.text(max_size=3), st.none())


@BOUNDED
@given(z=ARRAYS, obs=ARRAYS)
@example(z=None, obs=np.full((4,), 1.41e20))  # once drawn: NaN actions on some CPUs
def test_skills_and_observations_work_or_say_what_is_wrong(state_model, z, obs):
    try:
        state_model.set_skill(z)
    except ValueError as exc:
        assert one_line(exc), exc
        z = None
    if z is None:
        state_model.set_skill(np.ones(TINY_ALGO["z_dim"]))
    try:
        action, _ = state_model.predict(obs)
    except ValueError as exc:
        assert one_line(exc), exc
        return
    assert np.all(np.abs(action) <= 1)  # NaN fails this too


def test_predict_refuses_observations_beyond_the_float32_range_it_names(state_model):
    from srcp_sb3.srcp.identity import OBS_LIMIT

    state_model.set_skill(np.ones(TINY_ALGO["z_dim"]))
    for big in (1.41e20, -1e30, 1e39):
        with pytest.raises(ValueError, match=r"must lie in \[-1e\+06, 1e\+06\]") as exc:
            state_model.predict(np.full((4,), big))
        assert one_line(exc.value)
    for edge in (OBS_LIMIT, -OBS_LIMIT):
        for deterministic in (True, False):
            action, _ = state_model.predict(np.full((2, 4), edge), deterministic=deterministic)
            assert np.all(np.abs(action) <= 1)


@BOUNDED
@given(rewards=ARRAYS)
def test_infer_skill_works_or_says_what_is_wrong(state_model, rewards):
    obs = make_env().get_wrapper_attr("dataset").sample_labelled(
        20, "reach_top_left", np.random.default_rng(0))["next_obs"]
    try:
        z = state_model.infer_skill(rewards=rewards, obs=obs)
    except ValueError as exc:
        assert one_line(exc), exc
        return
    assert z.shape == (TINY_ALGO["z_dim"],) and np.all(np.isfinite(z))


@settings(max_examples=15, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(flag=st.sampled_from(["--steps", "--batch-size", "--checkpoint-every", "--eval-every",
                             "--eval-episodes", "--seed"]),
       value=st.one_of(st.integers(-10, 0).map(str), st.floats(0.1, 9.9).map(str),
                       st.text(alphabet="abc-+.", min_size=1, max_size=3)))
def test_bad_numeric_flags_are_one_line_and_leave_nothing(tmp_path_factory, capsys, flag, value):
    if flag in ("--checkpoint-every", "--eval-every") and value.lstrip("+") in ("0", "-0"):
        return  # 0 means off: a valid value
    out = tmp_path_factory.mktemp("run") / "run"
    args = ["pretrain", "--domain", "walker", "--dataset", str(out.parent / "no_data"),
            "--obs-type", "states", "--out", str(out), "--no-progress", flag, value]
    try:
        code = main(args)
    except SystemExit as exc:  # argparse: "argument --flag: ..."
        code = exc.code
    assert code not in (0, None)
    err = capsys.readouterr().err.strip().splitlines()
    assert err and err[-1].startswith("srcp pretrain: error:"), err
    assert not out.exists()


FIELDS = ["method", "domain", "dataset", "steps", "seed", "obs_type", "batch_size",
          "checkpoint_every", "eval_every", "eval_episodes", "precision", "policy_kwargs"]


@BOUNDED
@given(field=st.sampled_from(FIELDS),
       value=st.one_of(ODD_NUMBERS, st.lists(st.integers(), max_size=2),
                       st.dictionaries(st.text(max_size=2), st.integers(), max_size=2)))
def test_a_config_json_loads_or_says_which_file_and_field(tmp_path_factory, field, value):
    run = tmp_path_factory.mktemp("cfg")
    base = json.loads(json.dumps(RunConfig(domain="walker", dataset="/data/walker/rnd",
                                           obs_type="states").__dict__))
    base[field] = value
    (run / "config.json").write_text(json.dumps(base))
    try:
        cfg = RunConfig.load(run)
    except ValueError as exc:
        assert one_line(exc) and "config.json" in str(exc), exc
        return
    assert getattr(cfg, field) == value


def test_properties_module_makes_envs_through_gymnasium_too():
    with pytest.raises(ValueError, match="frame_stack must be a positive integer"):
        gym.make("SRCP/PointMassMazeStates-v0", frame_stack=0)
