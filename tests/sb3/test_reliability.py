"""Bad input and misuse: a model of another domain, out-of-space observations, missing or
truncated model files, runs that would lose a finished model, names that escape folders."""

import json
import zipfile

import gymnasium as gym
import numpy as np
import pytest
from fakes import TINY_ALGO, TINY_POLICY, DatasetWrapper, FakeDataset, make_env

import srcp_gym  # noqa: F401
from srcp_sb3 import SRCP

PIXELS = {"image_size": 32, "render_quality": "fast"}


@pytest.fixture(scope="module")
def walker_pixel_model(tmp_path_factory):
    data = FakeDataset("SRCP/WalkerPixels-v0", n_episodes=1, episode_len=6, **PIXELS)
    env = DatasetWrapper(gym.make("SRCP/WalkerPixels-v0", **PIXELS), data)
    model = SRCP("CnnPolicy", env, seed=0, policy_kwargs=dict(TINY_POLICY), **TINY_ALGO)
    path = tmp_path_factory.mktemp("models") / "walker.zip"
    model.save(path)
    return model, path


def test_a_model_refuses_an_env_of_another_domain_or_look(walker_pixel_model):
    model, path = walker_pixel_model
    assert model.domain == "walker" and model.tasks == ("stand", "walk", "run", "flip")
    assert model.render_settings["render_quality"] == "fast"
    # Cheetah pixels have the same shapes and action size: only the recorded domain tells.
    with pytest.raises(ValueError, match="trained on 'walker'; the env is 'cheetah'"):
        SRCP.load(path, env=gym.make("SRCP/CheetahPixels-v0", **PIXELS))
    with pytest.raises(ValueError, match="render_quality"):
        SRCP.load(path, env=gym.make("SRCP/WalkerPixels-v0", image_size=32))
    loaded = SRCP.load(path, env=gym.make("SRCP/WalkerPixels-v0", **PIXELS))
    assert loaded.domain == "walker"
    with pytest.raises(ValueError, match="trained on 'walker'"):
        loaded.set_env(gym.make("SRCP/CheetahPixels-v0", **PIXELS))


def test_predict_checks_observations_against_the_space(walker_pixel_model):
    model, _ = walker_pixel_model
    model.set_skill(np.ones(TINY_ALGO["z_dim"]))
    good = np.zeros((1, 9, 32, 32), np.uint8)
    assert model.predict(good)[0].shape == (1, 6)
    with pytest.raises(ValueError, match="uint8.*not normalised floats"):
        model.predict(good.astype(np.float32) / 255)
    with pytest.raises(ValueError, match="uint8"):
        model.predict(np.full((1, 9, 32, 32), 1000))
    states = SRCP("MlpPolicy", make_env(), policy_kwargs=dict(TINY_POLICY), **TINY_ALGO)
    states.set_skill(np.ones(TINY_ALGO["z_dim"]))
    bad = np.zeros((2, 4), np.float32)
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match="finite"):
        states.predict(bad)


@pytest.mark.parametrize(("shape", "match"), [
    ((1, 9, 16, 16), r"must have shape \(9, 32, 32\) or \(N, \*\(9, 32, 32\)\), got "
                     r"\(1, 9, 16, 16\)"),
    ((1, 32, 32, 9), r"look channels-last"),
    ((1, 1, 9, 32, 32), r"got \(1, 1, 9, 32, 32\)"),
])
def test_predict_names_the_expected_shape(walker_pixel_model, shape, match):
    model, _ = walker_pixel_model
    model.set_skill(np.ones(TINY_ALGO["z_dim"]))
    with pytest.raises(ValueError, match=match):
        model.predict(np.zeros(shape, np.uint8))


def test_missing_or_truncated_model_files_say_so(walker_pixel_model, tmp_path):
    _, path = walker_pixel_model
    with pytest.raises(FileNotFoundError, match=r"x or .*x\.zip\.$"):
        SRCP.load(tmp_path / "x")
    with pytest.raises(FileNotFoundError, match=r"nope\.zip\.$"):
        SRCP.load(tmp_path / "nope.zip")
    cut = tmp_path / "cut.zip"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(ValueError, match="not a complete SRCP model file"):
        SRCP.load(cut)
    emptied = tmp_path / "emptied.zip"
    with zipfile.ZipFile(emptied, "w") as z:
        z.writestr("other", json.dumps({}))
    with pytest.raises(ValueError, match="not a complete SRCP model file"):
        SRCP.load(emptied)


def test_a_skill_off_the_sphere_is_warned_about():
    model = SRCP("MlpPolicy", make_env(), policy_kwargs=dict(TINY_POLICY), **TINY_ALGO)
    d = TINY_ALGO["z_dim"]
    with pytest.warns(UserWarning, match="far from"):
        model.set_skill(np.full(d, 10.0))
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model.set_skill(np.sqrt(d) * np.eye(d)[0])  # on the sphere: silent
        model.set_skill(np.zeros(d))  # the null skill, on purpose: silent


def test_an_inference_budget_above_the_dataset_is_capped_and_said(capsys):
    from fakes import tiny_state_dataset

    from srcp_sb3.evaluation import evaluate_zero_shot

    model = SRCP("MlpPolicy", make_env(), policy_kwargs=dict(TINY_POLICY), **TINY_ALGO)
    data = tiny_state_dataset()
    with pytest.warns(UserWarning, match=f"holds {data.n_transitions} transitions"):
        result = evaluate_zero_shot(
            model, data, lambda t: srcp_gym.SRCPEnv("point_mass_maze", t, obs_type="states",
                                                    max_episode_steps=3),
            ["reach_top_left"], n_episodes=1, n_inference=10**6, progress_bar=False)
    assert result.n_inference == data.n_transitions


def test_mistyped_network_sizes_are_one_line(tmp_path, capsys):
    from test_cli import collect_args, pretrain_args

    from srcp_sb3.cli import main

    data = tmp_path / "walker"
    assert main(collect_args("walker", data, episodes=1, steps=10)) == 0
    args = pretrain_args(data, tmp_path / "run", 1)
    args[args.index("--policy-kwargs") + 1] = json.dumps({"sf_hidden_dim": "wide"})
    assert main(args) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and "error" in err
    assert not (tmp_path / "run" / "config.json").exists()


def test_a_model_saved_without_its_optimisers_acts_the_same_and_refuses_to_train(tmp_path):
    """save(..., include_optimizer=False) drops Adam's states (about two thirds of a full-size
    model file); the file predicts as the full one and says why it cannot resume."""
    model = SRCP("MlpPolicy", make_env(), seed=0, policy_kwargs=dict(TINY_POLICY), **TINY_ALGO)
    model.learn(2)
    model.save(tmp_path / "full")
    model.save(tmp_path / "slim", include_optimizer=False)
    assert not model.inference_only  # the live model still trains
    model.learn(1)
    with zipfile.ZipFile(tmp_path / "slim.zip") as z:
        assert not [n for n in z.namelist() if "optimizer" in n]
    assert (tmp_path / "slim.zip").stat().st_size < 0.6 * (tmp_path / "full.zip").stat().st_size
    full = SRCP.load(tmp_path / "full", env=make_env())
    slim = SRCP.load(tmp_path / "slim", env=make_env())
    obs = np.zeros((3, 4), np.float32)
    for m in (full, slim):
        m.set_skill(np.ones(TINY_ALGO["z_dim"]))
    np.testing.assert_array_equal(full.predict(obs, deterministic=True)[0],
                                  slim.predict(obs, deterministic=True)[0])
    assert slim.infer_skill(task="reach_top_left").shape == (TINY_ALGO["z_dim"],)
    with pytest.raises(ValueError, match="saved without its optimiser states"):
        slim.learn(1)


@pytest.mark.parametrize("name, value", [
    ("z_dim", 3), ("encoder_trunk", False), ("policy_kwargs", {"sf_hidden_dim": 8}),
    ("observation_space", gym.spaces.Box(-1, 1, (5,))),
    ("action_space", gym.spaces.Box(-1, 1, (3,))),
    ("precision", "bf16"), ("compile", True)])
def test_what_shapes_the_networks_is_read_only_after_the_build(tmp_path, name, value):
    """model.z_dim = 3 after a load was taken, and the saved file then failed to load."""
    model = SRCP("MlpPolicy", make_env(), seed=0, policy_kwargs=dict(TINY_POLICY), **TINY_ALGO)
    model.save(tmp_path / "m")
    loaded = SRCP.load(tmp_path / "m", env=make_env())
    for m in (model, loaded):
        with pytest.raises(AttributeError) as info:
            setattr(m, name, value)
        assert str(info.value).startswith(f"{name} is fixed once the model is built")
        assert "\n" not in str(info.value)
        setattr(m, name, getattr(m, name))  # the same value is fine
    loaded.save(tmp_path / "again")
    SRCP.load(tmp_path / "again", env=make_env())


def test_policy_kwargs_cannot_change_under_a_built_model(tmp_path):
    """The caller's dict, edited for the next model, relabelled the first one's networks, and
    an edit in place slipped past the read-only attribute: the saved file then failed to load."""
    kwargs = dict(TINY_POLICY)
    model = SRCP("MlpPolicy", make_env(), seed=0, policy_kwargs=kwargs, **TINY_ALGO)
    kwargs["sf_hidden_dim"] = 8  # the user's dict, reused for another model
    assert model.policy_kwargs["sf_hidden_dim"] == TINY_POLICY["sf_hidden_dim"]
    model.save(tmp_path / "m")
    loaded = SRCP.load(tmp_path / "m", env=make_env())
    for m in (model, loaded):
        for edit in (lambda k: k.__setitem__("sf_hidden_dim", 8), lambda k: k.update(x=1),
                     lambda k: k.pop("sf_hidden_dim"), lambda k: k.clear()):
            with pytest.raises(AttributeError, match="policy_kwargs is fixed once the model"):
                edit(m.policy_kwargs)
        assert m.policy_kwargs["sf_hidden_dim"] == TINY_POLICY["sf_hidden_dim"]
    loaded.save(tmp_path / "again")
    assert SRCP.load(tmp_path / "again", env=make_env()).policy_kwargs == loaded.policy_kwargs


def test_predict_takes_lists_as_sb3_does(walker_pixel_model):
    """predict(obs.tolist()) gave an AttributeError from inside SB3."""
    model, _ = walker_pixel_model
    model.set_skill(np.ones(TINY_ALGO["z_dim"]))
    obs = np.random.default_rng(0).integers(0, 256, (1, 9, 32, 32), dtype=np.uint8)
    want = model.predict(obs, deterministic=True)[0]
    np.testing.assert_array_equal(model.predict(obs.tolist(), deterministic=True)[0], want)
    with pytest.raises(ValueError, match="uint8"):
        model.predict((obs.astype(np.int64) + 300).tolist())  # out of range: refused, not wrapped
