"""The assembled SRCP algorithm: SB3 contract, gradient routing, round trips, bad input."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from fakes import (
    TINY_ALGO,
    TINY_POLICY,
    DatasetWrapper,
    NaNDataset,
    make_env,
    tiny_pixel_dataset,
    tiny_state_dataset,
)
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import KVWriter, Logger

from srcp_sb3 import SRCP
from srcp_sb3.common.callbacks import ZeroShotEvalCallback
from srcp_sb3.methods import PRESETS
from srcp_sb3.srcp import NonFiniteLossError

KINDS = ["states", "pixels"]


def make_model(kind: str = "states", env=None, **kw) -> SRCP:
    policy = "CnnPolicy" if kind == "pixels" else "MlpPolicy"
    env = make_env(kind) if env is None else env
    args = {**TINY_ALGO, "seed": 0, "policy_kwargs": dict(TINY_POLICY), **kw}
    return SRCP(policy, env, **args)


def sample_obs(kind: str, n: int = 5) -> np.ndarray:
    ds = tiny_pixel_dataset() if kind == "pixels" else tiny_state_dataset()
    return ds.sample(n, np.random.default_rng(123))["obs"]


def state_dicts_equal(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        torch.equal(a[k], b[k]) for k in a if torch.is_tensor(a[k])
    )


def optimizer_states_equal(a: dict, b: dict) -> bool:
    sa, sb = a["state"], b["state"]
    return sa.keys() == sb.keys() and all(
        torch.equal(torch.as_tensor(sa[i][k]), torch.as_tensor(sb[i][k]))
        for i in sa
        for k in sa[i]
    )


# ----- end to end ---------------------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
def test_learn_save_load_round_trip(kind, tmp_path):
    model = make_model(kind)
    assert model.replay_buffer is None
    model.learn(4, log_interval=0)
    assert model.num_timesteps == 4 and model._n_updates == 4
    assert model.last_losses and all(np.isfinite(v) for v in model.last_losses.values())
    for key in ("rep_loss", "sf_loss", "phi_loss", "actor_loss", "bc_loss", "q"):
        assert key in model.last_losses

    z = model.infer_skill("reach_top_left")
    obs = sample_obs(kind)
    a1, _ = model.set_skill(z).predict(obs, deterministic=True)
    assert a1.shape == (5, 2) and np.all(np.abs(a1) <= 1)

    path = tmp_path / "srcp_model"
    model.save(path)
    loaded = SRCP.load(path, env=make_env(kind))
    assert loaded.replay_buffer is None
    expected = tiny_pixel_dataset() if kind == "pixels" else tiny_state_dataset()
    assert loaded.dataset is expected  # the env's dataset is attached again
    np.testing.assert_array_equal(loaded.skill, z)
    a2, _ = loaded.predict(obs, deterministic=True)
    np.testing.assert_array_equal(a1, a2)
    # Every network and optimizer state round-trips.
    p1, p2 = model.get_parameters(), loaded.get_parameters()
    assert p1.keys() == p2.keys()
    assert {"policy.encoder_optimizer", "policy.actor_optimizer"} <= set(p1)
    assert state_dicts_equal(p1["policy"], p2["policy"])
    for key in p1:
        if key != "policy":
            assert optimizer_states_equal(p1[key], p2[key]), key
    # Hyperparameters come back too, and training continues.
    assert loaded.z_dim == model.z_dim and loaded.batch_size == model.batch_size
    loaded.learn(2, reset_num_timesteps=False, log_interval=0)
    assert loaded.num_timesteps == 6


@pytest.mark.parametrize("kind", KINDS)
def test_same_seed_same_parameters(kind):
    a = make_model(kind, seed=3).learn(3, log_interval=0)
    b = make_model(kind, seed=3).learn(3, log_interval=0)
    c = make_model(kind, seed=4).learn(3, log_interval=0)
    sa, sb, sc = (m.policy.state_dict() for m in (a, b, c))
    assert state_dicts_equal(sa, sb)
    assert not state_dicts_equal(sa, sc)


def test_trunk_defaults_follow_the_authors():
    assert make_model("pixels").policy.encoder.repr_dim == TINY_POLICY["repr_dim"]
    hilp = make_model("pixels", **PRESETS["hilp"])
    assert hilp.encoder_trunk is False
    assert hilp.policy.encoder.repr_dim == hilp.policy.encoder.flat_dim
    assert make_model("pixels", **PRESETS["hilp"], encoder_trunk=True).encoder_trunk is True
    assert make_model("pixels", **PRESETS["srcp_no_cp"]).encoder_trunk is True


def test_env_free_training_from_a_dataset(tmp_path):
    ds = tiny_state_dataset()
    model = SRCP("MlpPolicy", None, dataset=ds, **TINY_ALGO, policy_kwargs=dict(TINY_POLICY))
    assert model.observation_space.shape == ds.observation_shape
    model.learn(2, log_interval=0)
    model.save(tmp_path / "m")
    loaded = SRCP.load(tmp_path / "m", dataset=ds)
    assert loaded.dataset is ds
    loaded.learn(1, log_interval=0)


# ----- gradient routing on the assembled train step ------------------------------------
def _spy_optimizer_steps(model: SRCP) -> dict[str, list[dict[str, bool]]]:
    """At every optimizer step, record which modules hold a nonzero gradient."""
    p = model.policy
    watched = {"encoder": p.encoder, "forward_map": p.forward_map, "actor": p.actor}
    rep = p.representation
    watched["features"] = rep.features if hasattr(rep, "features") else rep.backward_map
    record: dict[str, list[dict[str, bool]]] = {}

    def has_grad(module) -> bool:
        return any(q.grad is not None and bool(q.grad.abs().sum() > 0) for q in module.parameters())

    for name, opt in p.optimizers.items():
        original = opt.step

        def step(*args, _orig=original, _name=name, **kwargs):
            record.setdefault(_name, []).append({k: has_grad(m) for k, m in watched.items()})
            return _orig(*args, **kwargs)

        opt.step = step
    return record


@pytest.mark.parametrize("features", ["hilp", "fb"])
def test_saliency_dynamics_encoder_gets_no_sr_or_actor_gradient(features):
    model = make_model("pixels", features=features)
    record = _spy_optimizer_steps(model)
    model.learn(1, log_interval=0)
    (enc,) = record["encoder_optimizer"]
    # The dynamics loss trains the encoder, and nothing else gets a gradient from it.
    assert enc == {"encoder": True, "forward_map": False, "actor": False, "features": False}
    (sf,) = record["sf_optimizer"]
    (feat,) = record["features_optimizer"]
    (act,) = record["actor_optimizer"]
    assert sf["forward_map"] and feat["features"] and act["actor"]
    assert not sf["encoder"] and not feat["encoder"] and not act["encoder"]
    assert not act["forward_map"]  # the actor loss does not train ψ


@pytest.mark.parametrize("features", ["hilp", "fb"])
def test_sr_trained_encoder_gets_sr_gradient_but_not_actor_gradient(features):
    model = make_model("pixels", features=features, encoder_loss="sr")
    assert not hasattr(model.policy.objective, "icm")
    record = _spy_optimizer_steps(model)
    model.learn(1, log_interval=0)
    (sf,) = record["sf_optimizer"]
    (enc,) = record["encoder_optimizer"]
    (act,) = record["actor_optimizer"]
    assert sf["encoder"] and sf["forward_map"] and sf["features"]
    assert enc["encoder"]
    assert not act["encoder"]


# ----- SB3 contract --------------------------------------------------------------------
class _Capture(KVWriter):
    def __init__(self) -> None:
        self.dumps: list[dict] = []

    def write(self, key_values, key_excluded, step=0) -> None:
        self.dumps.append(dict(key_values, _step=step))


class _Counter(BaseCallback):
    def __init__(self, stop_at: int | None = None) -> None:
        super().__init__()
        self.stop_at = stop_at
        self.started = self.ended = 0

    def _on_training_start(self) -> None:
        self.started += 1

    def _on_step(self) -> bool:
        return self.stop_at is None or self.n_calls < self.stop_at

    def _on_training_end(self) -> None:
        self.ended += 1


def test_callbacks_early_stop_and_continuation():
    model = make_model()
    cb = _Counter(stop_at=3)
    model.learn(10, callback=cb, log_interval=0)
    assert (cb.started, cb.n_calls, cb.ended) == (1, 3, 1)
    assert model.num_timesteps == 3
    model.learn(2, reset_num_timesteps=False, log_interval=0, progress_bar=True)
    assert model.num_timesteps == 5 and model._n_updates == 5
    model.learn(2, log_interval=0)
    assert model.num_timesteps == 2 and model._n_updates == 7


def test_logger_records_every_loss():
    model = make_model("pixels")
    capture = _Capture()
    model.set_logger(Logger(folder=None, output_formats=[capture]))
    model.learn(4, log_interval=2)
    assert [d["_step"] for d in capture.dumps] == [2, 4]
    keys = set(capture.dumps[-1])
    for name in ("rep_loss", "forward_error_masked", "sf_loss", "phi_loss", "actor_loss",
                 "q_loss", "bc_loss", "bc_uncond_loss", "q", "learning_rate", "n_updates"):
        assert f"train/{name}" in keys, name
    assert all(np.isfinite(v) for k, v in capture.dumps[-1].items() if k.startswith("train/"))


def test_learning_rate_schedule_keeps_the_phi_multiplier():
    model = make_model(learning_rate=lambda progress: 1e-3 * progress)
    model.learn(4, log_interval=0)
    lr = 1e-3 * (1 - 3 / 4)  # the schedule at the last step
    p = model.policy
    assert p.sf_optimizer.param_groups[0]["lr"] == pytest.approx(lr)
    assert p.actor_optimizer.param_groups[0]["lr"] == pytest.approx(lr)
    assert p.features_optimizer.param_groups[0]["lr"] == pytest.approx(5 * lr)


def test_get_and_set_parameters():
    a, b = make_model(seed=0), make_model(seed=1)
    a.learn(2, log_interval=0)
    a.set_skill(np.ones(8, np.float32))
    b.set_parameters(a.get_parameters())
    assert state_dicts_equal(a.policy.state_dict(), b.policy.state_dict())
    np.testing.assert_array_equal(b.skill, np.ones(8))
    obs = sample_obs("states")
    np.testing.assert_array_equal(
        a.predict(obs, deterministic=True)[0], b.predict(obs, deterministic=True)[0]
    )


def test_tensorboard_logging(tmp_path):
    pytest.importorskip("tensorboard")
    model = make_model(tensorboard_log=str(tmp_path))
    model.learn(2, log_interval=1)
    assert any(tmp_path.rglob("events.out.tfevents*"))


def test_zero_shot_eval_callback_hook():
    calls = []

    def eval_fn(model):
        calls.append(model.num_timesteps)
        model.set_skill(model.infer_skill("reach_top_left"))
        return {"score": float(len(calls)), "stop": len(calls) == 2}

    model = make_model()
    model.set_skill(np.ones(8))
    cb = ZeroShotEvalCallback(eval_fn, eval_freq=2)
    model.learn(10, callback=cb, log_interval=0)
    assert calls == [2, 4] and model.num_timesteps == 4
    assert [r["score"] for _, r in cb.evaluations] == [1.0, 2.0]
    np.testing.assert_array_equal(model.skill, np.ones(8))  # restored after evaluating


# ----- skills and acting ---------------------------------------------------------------
def test_predict_noise_is_fixed_only_when_deterministic():
    model = make_model().learn(2, log_interval=0)
    obs = sample_obs("states")
    with pytest.raises(RuntimeError, match="No skill set"):
        model.predict(obs)
    assert model.set_skill(model.infer_skill("reach_top_left")) is model
    d1, _ = model.predict(obs, deterministic=True)
    d2, _ = model.predict(obs, deterministic=True)
    s1, _ = model.predict(obs)
    s2, _ = model.predict(obs)
    np.testing.assert_array_equal(d1, d2)
    assert not np.array_equal(s1, s2)
    single, _ = model.predict(obs[0], deterministic=True)
    assert single.shape == (2,)


def test_ddpg_actor_acts_with_its_mean_when_deterministic():
    model = make_model(actor="ddpg").learn(1, log_interval=0)
    model.set_skill(np.ones(8))
    obs = torch.as_tensor(sample_obs("states"))
    mean = model.policy.actor(model.policy.encoder(obs), torch.ones(5, 8) * 1.0)
    np.testing.assert_allclose(
        model.predict(obs.numpy(), deterministic=True)[0], mean.detach().numpy(), atol=1e-6
    )


def test_skill_shapes_and_validation():
    model = make_model()
    with pytest.raises(ValueError, match=r"\(8,\)"):
        model.set_skill(np.zeros(7))
    with pytest.raises(ValueError, match="shape"):
        model.set_skill(np.zeros((3, 8)))  # the model has one env
    with pytest.raises(ValueError, match="NaN"):
        model.set_skill(np.full(8, np.nan))
    with pytest.raises(ValueError):
        model.set_skill("abc")
    model.set_skill(np.zeros((1, 8)))
    model.set_skill(None)
    assert model.skill is None

    free = SRCP("MlpPolicy", None, dataset=tiny_state_dataset(), **TINY_ALGO,
                policy_kwargs=dict(TINY_POLICY))
    z = np.random.default_rng(0).normal(size=(5, 8))
    a, _ = free.set_skill(z).predict(sample_obs("states", 5), deterministic=True)
    assert a.shape == (5, 2)
    with pytest.raises(ValueError, match="rows"):
        free.predict(sample_obs("states", 4))


def test_infer_skill_paths_agree():
    model = make_model().learn(2, log_interval=0)
    ds = tiny_state_dataset()
    data = ds.sample_labelled(200, "reach_top_left", np.random.default_rng(7))
    z_task = model.infer_skill("reach_top_left", n_samples=200, seed=7)
    z_rew = model.infer_skill(rewards=data["reward"], obs=data["next_obs"])
    # lstsq on ~20 kept rows amplifies float32 noise of the feature pass: compare loosely.
    np.testing.assert_allclose(z_task, z_rew, atol=2e-3)
    z_all = model.infer_skill(rewards=data["reward"], obs=data["next_obs"], quantile=None)
    assert z_all.shape == (8,)
    # "model" (the default, shown as such in the signature) is the model's reward_quantile.
    z_model = model.infer_skill(rewards=data["reward"], obs=data["next_obs"], quantile="model")
    z_q = model.infer_skill(rewards=data["reward"], obs=data["next_obs"],
                            quantile=model.reward_quantile)
    np.testing.assert_allclose(z_model, z_rew, atol=2e-3)
    np.testing.assert_allclose(z_q, z_rew, atol=2e-3)
    with pytest.raises(ValueError, match="'model'"):
        model.infer_skill(rewards=data["reward"], obs=data["next_obs"], quantile="0.9")
    with pytest.raises(ValueError):
        model.infer_skill()
    with pytest.raises(ValueError):
        model.infer_skill(rewards=np.ones(3), obs=data["next_obs"])
    with pytest.raises(ValueError):
        model.infer_skill("reach_top_left", rewards=np.ones(3))


@pytest.mark.parametrize("features", ["hilp", "fb"])
def test_constant_rewards_are_an_error_not_the_null_skill(features):
    """A sparse task never reached in the sample would otherwise give z = 0 (CFG's ∅)."""
    model = make_model(features=features).learn(1, log_interval=0)
    obs = sample_obs("states", 50)
    with pytest.raises(ValueError, match="All 50 rewards are equal.*more transitions"):
        model.infer_skill(rewards=np.zeros(50), obs=obs)
    rewards = np.zeros(50)
    rewards[3] = 1.0
    z = model.infer_skill(rewards=rewards, obs=obs)
    assert np.isclose(np.linalg.norm(z), np.sqrt(8), atol=1e-4)


def test_skill_for_goal():
    model = make_model().learn(1, log_interval=0)
    obs = sample_obs("states", 4)
    z = model.skill_for_goal(obs[0], obs[1])
    assert z.shape == (8,) and np.isclose(np.linalg.norm(z), np.sqrt(8), atol=1e-4)
    assert model.skill_for_goal(obs, obs[0]).shape == (4, 8)
    with pytest.raises(ValueError, match="obs"):
        model.skill_for_goal(obs[0])
    fb = make_model(features="fb").learn(1, log_interval=0)
    assert fb.skill_for_goal(obs).shape == (4, 8)


# ----- bad input -----------------------------------------------------------------------
def test_observation_space_must_match_the_policy():
    with pytest.raises(ValueError, match="CnnPolicy"):
        SRCP("CnnPolicy", make_env("states"))
    with pytest.raises(ValueError, match="MlpPolicy"):
        SRCP("MlpPolicy", make_env("pixels"))
    dict_env = gym.make("SRCP/PointMassMazeStates-v0")
    dict_env = gym.wrappers.TransformObservation(
        dict_env, lambda o: {"state": o}, gym.spaces.Dict({"state": dict_env.observation_space})
    )
    with pytest.raises(ValueError):
        SRCP("MlpPolicy", dict_env)


def test_dataset_must_match_the_env():
    ds = tiny_state_dataset()

    class WrongActions:
        def __getattr__(self, name):
            return 3 if name == "action_dim" else getattr(ds, name)

    with pytest.raises(ValueError, match="action"):
        make_model(env=DatasetWrapper(gym.make("SRCP/PointMassMazeStates-v0"), WrongActions()))
    with pytest.raises(ValueError, match="action"):
        make_model(dataset=WrongActions())
    with pytest.raises(ValueError, match="observations"):
        make_model("pixels", dataset=ds)
    with pytest.raises(ValueError, match="action"):
        make_model(env=DatasetWrapper(gym.make("SRCP/WalkerStates-v0"), ds))

    class OtherDomain:  # same shapes, other domain: the dataset's own check_env catches it
        domain = "walker"

        def __getattr__(self, name):
            return getattr(ds, name)

        def check_env(self, env):
            type(ds).check_env(self, env)

    with pytest.raises(ValueError, match="domain"):
        make_model(env=DatasetWrapper(gym.make("SRCP/PointMassMazeStates-v0"), OtherDomain()))


def test_no_dataset_is_a_clear_error():
    model = SRCP("MlpPolicy", gym.make("SRCP/PointMassMazeStates-v0"), **TINY_ALGO,
                 policy_kwargs=dict(TINY_POLICY))
    with pytest.raises(RuntimeError, match="dataset"):
        model.learn(1)
    with pytest.raises(RuntimeError, match="dataset"):
        model.infer_skill("reach_top_left")


def test_nan_in_batch_stops_training_with_the_loss_name():
    model = make_model(dataset=NaNDataset(tiny_state_dataset()))
    before = {k: v.clone() for k, v in model.policy.state_dict().items() if torch.is_tensor(v)}
    with pytest.raises(NonFiniteLossError, match=r"rep_loss .*'obs'"):
        model.learn(3, log_interval=0)
    assert model.num_timesteps == 0
    after = model.policy.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before)  # nothing was applied


def test_diverged_network_is_reported_with_the_loss_name():
    model = make_model()
    with torch.no_grad():
        for q in model.policy.actor.parameters():
            q.fill_(float("nan"))
    with pytest.raises(NonFiniteLossError, match="sf_loss.*diverged"):
        model.learn(1, log_interval=0)


def test_policy_kwargs_cannot_override_constructor_switches():
    with pytest.raises(ValueError, match="z_dim"):
        make_model(policy_kwargs={**TINY_POLICY, "z_dim": 4})
    with pytest.raises(ValueError, match="encoder_loss"):
        make_model(encoder_loss="bogus")


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
@pytest.mark.parametrize("kind", KINDS)
def test_cuda_end_to_end(kind, tmp_path):
    model = make_model(kind, device="cuda")
    assert model.policy.device.type == "cuda"
    model.learn(3, log_interval=0)
    assert all(np.isfinite(v) for v in model.last_losses.values())
    z = model.infer_skill("reach_top_left")
    obs = sample_obs(kind)
    a1, _ = model.set_skill(z).predict(obs, deterministic=True)
    model.save(tmp_path / "m")
    loaded = SRCP.load(tmp_path / "m", env=make_env(kind), device="cuda")
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], a1, atol=1e-6)
    cpu = SRCP.load(tmp_path / "m", env=make_env(kind), device="cpu")
    np.testing.assert_allclose(cpu.predict(obs, deterministic=True)[0], a1, atol=1e-4)


def test_progress_bar_counts_gradient_steps(capsys):
    model = make_model()
    model.learn(3, log_interval=0)
    model.learn(4, reset_num_timesteps=False, log_interval=0, progress_bar=True)
    text = capsys.readouterr().err
    assert "pretraining" in text and "7/7" in text and "3/7" in text


def test_prefetching_trains_on_the_same_batches(tmp_path):
    """learn() draws the next batch in a thread; the batches, and so the parameters, are
    those of drawing in the loop, also across a save taken with a batch drawn ahead."""
    a, b = make_model(prefetch=True), make_model(prefetch=False)
    seen = []
    original = a._batch_to_tensors
    a._batch_to_tensors = lambda data: seen.append(data["obs"].copy()) or original(data)
    a.learn(3, log_interval=0)
    a.save(tmp_path / "mid")  # after learn: the drawn-ahead batch was given back
    a.learn(3, reset_num_timesteps=False, log_interval=0)
    b.learn(6, log_interval=0)
    assert state_dicts_equal(a.policy.state_dict(), b.policy.state_dict())
    c = make_model(prefetch=False)
    c.learn(3, log_interval=0)
    np.testing.assert_array_equal(seen[0], c.dataset.sample(
        c.batch_size, np.random.default_rng(0), 0.375, 0.99)["obs"])
    resumed = SRCP.load(tmp_path / "mid", env=make_env())
    resumed.learn(3, reset_num_timesteps=False, log_interval=0)
    assert state_dicts_equal(resumed.policy.state_dict(), b.policy.state_dict())


def test_a_checkpoint_taken_with_a_batch_drawn_ahead_resumes_exactly(tmp_path):
    from stable_baselines3.common.callbacks import BaseCallback

    class SaveAt2(BaseCallback):
        def _on_step(self):
            if self.model.num_timesteps == 2:
                self.model.save(tmp_path / "ckpt")
            return True

    full = make_model()
    full.learn(4, callback=SaveAt2(), log_interval=0)
    resumed = SRCP.load(tmp_path / "ckpt", env=make_env())
    assert resumed.num_timesteps == 2
    resumed.learn(2, reset_num_timesteps=False, log_interval=0)
    assert state_dicts_equal(resumed.policy.state_dict(), full.policy.state_dict())
