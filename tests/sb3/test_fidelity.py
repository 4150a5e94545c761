"""The authors' behaviour (docs/design.md §4-5) where it differs from a plain reading of the paper:
evaluation mode per actor, the baselines' inference filter, FB's detaches and skill mixing,
the cheetah variant's goal detach, evaluation rounds and the goal options."""

import numpy as np
import pytest
import torch
from fakes import TINY_ALGO, TINY_POLICY, make_env, tiny_state_dataset

import srcp_gym
from srcp_sb3 import HILP, SRCP
from srcp_sb3.common.skills import infer_skill_from_rewards
from srcp_sb3.evaluation import evaluate_goal_reaching, evaluate_zero_shot
from srcp_sb3.methods import method_kwargs


def tiny(method="srcp", **kwargs):
    kw = {**method_kwargs(method), **TINY_ALGO, **kwargs}
    return SRCP("MlpPolicy", make_env(), seed=0, policy_kwargs=dict(TINY_POLICY), **kw)


def a_batch(model, seed=0):
    data = model.dataset.sample(model.batch_size, np.random.default_rng(seed))
    return model._batch_to_tensors(data)


# ----- 1. evaluation mode per actor --------------------------------------------------------
@pytest.mark.parametrize("method, deterministic", [("srcp", False), ("srcp_no_cp", True),
                                                   ("hilp", True), ("fb", True),
                                                   ("srcp_fb", False)])
def test_each_actor_says_how_its_authors_evaluate_it(method, deterministic):
    assert tiny(method).eval_deterministic is deterministic


class ModeSpy:
    """Records the ``deterministic`` flag of every predict call."""

    def __init__(self, eval_deterministic):
        self.eval_deterministic, self.modes = eval_deterministic, []

    def infer_skill(self, rewards, obs):
        return np.ones(2)

    def set_skill(self, z, n_envs=None):
        return self

    def predict(self, obs, deterministic=False):
        self.modes.append(deterministic)
        return np.zeros((len(obs), 2), np.float32), None


def make_maze(task):
    return srcp_gym.SRCPEnv("point_mass_maze", task, obs_type="states", max_episode_steps=5)


@pytest.mark.parametrize("own, given, used", [(True, None, True), (False, None, False),
                                              (True, False, False), (False, True, True)])
def test_evaluation_uses_the_actors_mode_unless_told(own, given, used):
    spy = ModeSpy(own)
    result = evaluate_zero_shot(spy, tiny_state_dataset(), make_maze, ["reach_top_left"],
                                n_episodes=2, n_inference=50, deterministic=given,
                                progress_bar=False)
    assert set(spy.modes) == {used} and len(spy.modes) == 10
    assert result.deterministic is used and result.mode in result.filename
    assert result.mode == ("deterministic" if used else "stochastic")


def test_ddpg_evaluation_is_noise_free_and_the_sampler_is_not():
    """The protocol's default gives the same actions twice for DDPG, fresh noise for CP."""
    obs = tiny_state_dataset().sample(4, np.random.default_rng(0))["obs"]
    for method, same in (("hilp", True), ("srcp", False)):
        model = tiny(method).set_skill(np.ones(TINY_ALGO["z_dim"]))
        mode = model.eval_deterministic
        a, b = (model.predict(obs, deterministic=mode)[0] for _ in range(2))
        assert np.array_equal(a, b) is same


# ----- 3. the baselines as their authors built them ----------------------------------------
def test_reward_filter_belongs_to_the_srcp_agents_only():
    assert HILP("MlpPolicy", make_env(), policy_kwargs=dict(TINY_POLICY),
                **TINY_ALGO).reward_quantile is None
    for method in ("srcp", "srcp_no_se", "srcp_no_cp", "srcp_cheetah"):
        assert tiny(method).reward_quantile == 0.9
    assert tiny("hilp", reward_quantile=0.5).reward_quantile == 0.5


def test_hilp_infers_skills_from_every_labelled_transition():
    model = HILP("MlpPolicy", make_env(), seed=0, policy_kwargs=dict(TINY_POLICY), **TINY_ALGO)
    model.learn(3)
    data = tiny_state_dataset().sample_labelled(120, "reach_top_left", np.random.default_rng(1))
    r = np.random.default_rng(2).normal(size=120).astype(np.float32)
    z = model.infer_skill(rewards=r, obs=data["next_obs"])
    phi = model.basic_features(data["next_obs"]).cpu()
    every = infer_skill_from_rewards(phi, torch.as_tensor(r), None).numpy()
    top = infer_skill_from_rewards(phi, torch.as_tensor(r), 0.9).numpy()
    # lstsq on φ with condition number ~300: float32 rounding that depends on the thread
    # count (another test may have set it) moves z by up to 6e-6; the filter moves it by ~1.6.
    np.testing.assert_allclose(z, every, atol=1e-3)
    assert not np.allclose(z, top, atol=0.1)  # the filter would have changed the answer


def _backward_inputs(model):
    seen = []
    model.policy.representation.backward_map.register_forward_pre_hook(
        lambda mod, args: seen.append(args[0].requires_grad))
    return seen


@pytest.mark.parametrize("method", ["fb", "srcp_fb"])
def test_fb_trains_the_encoder_only_through_F(method):
    model = tiny(method)
    seen = _backward_inputs(model)
    enc = model.policy.encoder
    before = [p.detach().clone() for p in enc.parameters()]
    model.train_step(a_batch(model))
    assert seen and not any(seen)  # B never sees an encoding that carries encoder gradient
    assert any(not torch.equal(a, b) for a, b in zip(before, enc.parameters()))  # f still learns


@pytest.mark.parametrize("method, source", [("fb", "obs"), ("srcp_fb", "obs"),
                                            ("hilp", "next_obs")])
def test_training_skills_mix_features_of_the_right_states(monkeypatch, method, source):
    """FB mixes B(o_perm) of the current observations (fb_ddpg.py), HILP φ(s'_perm)."""
    import copy

    model = tiny(method)
    batch = a_batch(model)
    seen = []
    rep = model.policy.representation
    original = rep.training_skills
    monkeypatch.setattr(rep, "training_skills", lambda h, g: seen.append(h) or original(h, g))
    encoder = copy.deepcopy(model.policy.encoder)  # before the step moves it
    model.train_step(batch)
    with torch.no_grad():
        expected = encoder(batch[source])
        other = encoder(batch["next_obs" if source == "obs" else "obs"])
    torch.testing.assert_close(seen[0], expected)
    assert not torch.allclose(seen[0], other)


@pytest.mark.parametrize("method, goal_grad", [("srcp_cheetah", False), ("hilp", True),
                                               ("srcp", False)])
def test_cheetah_variant_detaches_the_goal_in_the_phi_loss(monkeypatch, method, goal_grad):
    import srcp_sb3.srcp.components.basic_features as algo

    seen = []
    original = algo.hilbert_feature_loss

    def spy(features, h, next_h, goal_h, *args, **kwargs):
        seen.append((h.requires_grad, goal_h.requires_grad))
        return original(features, h, next_h, goal_h, *args, **kwargs)

    monkeypatch.setattr(algo, "hilbert_feature_loss", spy)
    model = tiny(method)
    model.train_step(a_batch(model))
    obs_grad = method != "srcp"  # SR losses reach f through o in hilp and srcp_cheetah
    assert seen == [(obs_grad, goal_grad)]


# ----- 4. rounds and goal options ----------------------------------------------------------
class Echo:
    """infer_skill returns the mean of its rewards: each round's sample shows in its z."""

    eval_deterministic = False

    def __init__(self):
        self.skills, self.goal_calls = [], 0

    def infer_skill(self, rewards, obs):
        return np.array([float(np.mean(rewards)), float(len(rewards))])

    def set_skill(self, z, n_envs=None):
        self.skills.append(np.asarray(z))
        return self

    def skill_for_goal(self, goal_obs, obs):
        self.goal_calls += 1
        return np.asarray(goal_obs)[:, :2] - np.asarray(obs)[:, :2]

    def predict(self, obs, deterministic=False):
        return np.zeros((len(obs), 2), np.float32), None


def test_rounds_infer_a_fresh_skill_each_and_keep_their_returns():
    echo = Echo()
    result = evaluate_zero_shot(echo, tiny_state_dataset(), make_maze, ["reach_top_left"],
                                n_episodes=2, n_inference=30, n_rounds=3, progress_bar=False)
    assert len(result.round_returns["reach_top_left"]) == 3
    assert all(len(r) == 2 for r in result.round_returns["reach_top_left"])
    assert len(result.returns["reach_top_left"]) == 6 and result.n_episodes == 2
    skills = np.asarray(result.meta["skills"]["reach_top_left"])
    assert skills.shape == (3, 2) and len(set(skills[:, 0])) == 3  # three different samples
    assert "_r3_" in result.filename
    with pytest.raises(ValueError, match="n_rounds"):
        evaluate_zero_shot(echo, tiny_state_dataset(), make_maze, ["reach_top_left"],
                           n_rounds=0, progress_bar=False)


def test_goal_from_the_dataset_is_its_highest_reward_observation():
    from srcp_sb3.evaluation import goal_from_dataset

    data = tiny_state_dataset()

    class Rewarded:
        def __getattr__(self, name):
            return getattr(data, name)

        def sample_labelled(self, n, task, rng):
            batch = data.sample_labelled(n, task, rng)
            batch["reward"] = np.arange(len(batch["reward"]), dtype=np.float32)[::-1].copy()
            return batch

    rng = np.random.default_rng(0)
    expected = data.sample_labelled(40, "reach_top_left", np.random.default_rng(0))["next_obs"][0]
    np.testing.assert_array_equal(goal_from_dataset(None, Rewarded(), "reach_top_left", 40, rng),
                                  expected)
    class Unrewarded(Rewarded):
        def sample_labelled(self, n, task, rng):
            batch = data.sample_labelled(n, task, rng)
            batch["reward"] = np.zeros_like(batch["reward"])
            return batch

    with pytest.raises(ValueError, match="goal_source='target'"):
        goal_from_dataset(None, Unrewarded(), "reach_top_left", 40, np.random.default_rng(0))


@pytest.mark.parametrize("update, calls", [("per_step", 3 * 5), ("per_episode", 3)])
def test_goal_skill_update_per_step_or_per_episode(update, calls):
    echo = Echo()
    result = evaluate_goal_reaching(echo, make_maze, ["reach_top_left"], n_episodes=3,
                                    goal_source="target", skill_update=update,
                                    progress_bar=False)
    assert echo.goal_calls == calls
    assert result.settings == {"goal": "target", "skill": update}
    assert update in result.filename
