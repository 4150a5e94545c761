"""srcp_sb3.exploration: URLB's exploration agents' pure rewards, n-step buffer, and learn()."""

import inspect
import math

import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from srcp_gym import SRCPEnv
from srcp_sb3.exploration import AGENT_NAMES, EXPLORATION_AGENTS, get_agent
from srcp_sb3.exploration import functional as fn
from srcp_sb3.exploration.common import (
    ExplorationAlgorithm,
    NStepReplayBuffer,
    ParticleReward,
    RunningMeanStd,
)

TINY = {"hidden_dim": 32, "batch_size": 32, "learning_starts": 50, "buffer_size": 1000}
TINY_METHOD = {"rnd": {"rnd_rep_dim": 16}, "apt": {"icm_rep_dim": 16, "knn_k": 4},
               "proto": {"pred_dim": 8, "proj_dim": 16, "num_protos": 8, "queue_size": 32},
               "aps": {"sf_dim": 4, "knn_k": 4}, "diayn": {"skill_dim": 4},
               "smm": {}, "icm": {}, "disagreement": {"n_models": 3}}


@pytest.fixture(autouse=True)
def one_thread():
    """Tiny networks run fastest, and reproducibly, on one thread."""
    threads = th.get_num_threads()
    th.set_num_threads(1)
    yield
    th.set_num_threads(threads)


def tiny(name: str, env, seed: int = 0):
    return get_agent(name)("MlpPolicy", env, seed=seed, device="cpu", **TINY,
                           **TINY_METHOD[name])


# -- pure rewards ---------------------------------------------------------------------------------
def test_rnd_error_zero_when_predictor_equals_target():
    x = th.randn(5, 7)
    assert th.equal(fn.rnd_error(x, x.clone()), th.zeros(5, 1))
    assert fn.rnd_error(th.zeros(1, 2), th.tensor([[1.0, 3.0]])).item() == pytest.approx(5.0)
    assert fn.rnd_reward(th.tensor([[2.0]]), th.tensor([4.0]), 3.0).item() == pytest.approx(3.0)


def test_knn_distances_and_particle_reward_hand_computed():
    pts = th.tensor([[0.0], [1.0], [3.0], [7.0]])
    d = fn.knn_distances(pts, pts, 3)
    assert th.allclose(d, th.tensor([[0.0, 1, 3], [0, 1, 2], [0, 2, 3], [0, 4, 6]]))
    # the k-th neighbour only: log(1 + d_k)
    assert th.allclose(fn.particle_reward(d, avg=False, clip=-1.0),
                       th.log1p(th.tensor([[3.0], [2.0], [3.0], [6.0]])))
    # averaged over k after dividing by the scale and clipping
    r = fn.particle_reward(d, avg=True, clip=0.5, scale=2.0)
    expected = math.log(1 + np.mean([0.0, 0.0, 1.0]))  # d/2 - 0.5 -> [-.5, 0, 1] -> [0, 0, 1]
    assert r[0].item() == pytest.approx(expected)


def test_particle_reward_grows_with_distance_to_kth_neighbour():
    base = th.tensor([[0.0, 0.0], [0.1, 0.0], [0.0, 0.1]])
    far = [th.cat([base, th.tensor([[s, s]])]) for s in (0.5, 1.0, 2.0, 4.0)]
    rewards = [fn.particle_reward(fn.knn_distances(p, p, 2), avg=False)[-1].item() for p in far]
    assert all(a < b for a, b in zip(rewards, rewards[1:]))


def test_particle_reward_module_normalises_by_running_mean():
    pbe = ParticleReward(k=2, avg=False, clip=-1.0, rms=True)
    rep = th.tensor([[0.0], [2.0], [6.0]])  # 2nd neighbour distances 2, 2, 4; mean 8/3
    r = pbe(rep)
    mean = 8 / 3 * 3 / (3 + 1e-4)
    assert th.allclose(r, th.log1p(th.tensor([[2.0], [2.0], [4.0]]) / mean), atol=1e-6)


def test_running_mean_std_matches_numpy():
    rng = np.random.default_rng(0)
    data = rng.normal(3.0, 2.0, (300, 2)).astype(np.float32)
    rms = RunningMeanStd((2,), epsilon=1e-8)
    for chunk in np.split(data, [50, 60, 200]):
        rms.update(th.from_numpy(chunk))
    assert np.allclose(rms.mean.numpy(), data.mean(0), atol=1e-5)
    assert np.allclose(rms.var.sqrt().numpy(), data.std(0), atol=1e-5)
    assert float(rms.count) == pytest.approx(300)


def test_sinkhorn_is_doubly_stochastic():
    scores = th.randn(64, 8, generator=th.Generator().manual_seed(0))
    q = fn.sinkhorn_knopp(scores, n_iters=50)
    assert th.allclose(q.sum(1), th.ones(64), atol=1e-5)  # each sample: a distribution
    assert th.allclose(q.sum(0), th.full((8,), 64 / 8), rtol=1e-3)  # prototypes: equal mass
    q3 = fn.sinkhorn_knopp(scores / 10, n_iters=3)  # URLB's 3 iterations: close already
    assert th.allclose(q3.sum(0), th.full((8,), 8.0), rtol=0.05)
    assert (q >= 0).all()


def test_swav_and_queue_rewards():
    q = th.tensor([[1.0, 0.0], [0.0, 1.0]])
    log_p = th.log(th.tensor([[0.5, 0.5], [0.25, 0.75]]))
    assert fn.swav_loss(q, log_p).item() == pytest.approx(-(math.log(0.5) + math.log(0.75)) / 2)
    queue = th.tensor([[0.0, 0.0], [3.0, 4.0], [0.0, 1.0]])
    assert th.allclose(fn.queue_knn_reward(th.zeros(1, 2), queue, 2), th.tensor([[1.0]]))


def test_icm_forward_error_zero_for_perfect_model():
    s = th.randn(4, 3)
    assert th.equal(fn.forward_error(s, s.clone()), th.zeros(4, 1))
    assert fn.forward_error(th.zeros(1, 2), th.tensor([[3.0, 4.0]])).item() == 5.0
    assert fn.icm_reward(th.tensor([[5.0]]), 2.0).item() == pytest.approx(math.log(11.0))


def test_disagreement_zero_when_members_agree():
    pred = th.randn(1, 6, 3).expand(5, 6, 3)
    assert th.allclose(fn.ensemble_disagreement(pred), th.zeros(6, 1))
    two = th.tensor([[[0.0, 0.0]], [[2.0, 4.0]]])  # variances (unbiased) 2 and 8
    assert fn.ensemble_disagreement(two).item() == pytest.approx(5.0)


def test_diayn_reward_hand_computed():
    skill = th.tensor([[0.0, 1.0, 0.0, 0.0]])
    assert fn.diayn_reward(th.zeros(1, 4), skill).item() == pytest.approx(0.0, abs=1e-6)
    logits = th.tensor([[0.0, math.log(3.0), 0.0, 0.0]])  # q(z|s) = 3/6
    assert fn.diayn_reward(logits, skill).item() == pytest.approx(math.log(0.5) - math.log(0.25))


def test_aps_rewards_hand_computed():
    rep, task = th.tensor([[3.0, 4.0]]), th.tensor([[1.0, 0.0]])
    assert fn.sf_reward(rep, task).item() == pytest.approx(0.6)
    assert fn.aps_loss(rep, task).item() == pytest.approx(-0.6)


def test_smm_reward_hand_computed():
    r = fn.smm_reward(th.tensor([[2.0]]), th.tensor([[0.5]]), 4, 1.0, 2.0, 3.0)
    assert r.item() == pytest.approx(2.0 + 2 * math.log(4) + 1.5)


def test_schedule():
    assert fn.schedule(0.2, 10) == 0.2
    assert fn.schedule("linear(1.0,0.1,100)", 50) == pytest.approx(0.55)
    with pytest.raises(ValueError, match="schedule"):
        fn.schedule("cosine", 0)


def test_nstep_buffer_returns_n_step_transitions():
    obs_space = spaces.Box(-np.inf, np.inf, (1,), np.float32)
    act_space = spaces.Box(-1, 1, (1,), np.float32)
    buf = NStepReplayBuffer(20, obs_space, act_space, "cpu", n_steps=3, gamma=0.5, skill_dim=1)
    for t in range(8):  # episode ends (truncated) after t=4
        done = t == 4
        buf.add(np.array([[t]]), np.array([[t + 1]]), np.zeros((1, 1)), np.array([7.0]),
                np.array([done]), [{"TimeLimit.truncated": done}], skills=np.array([[t // 5]]))
    s = buf._get_samples(np.array([0, 3, 4, 6, 7]))
    assert s.observations[:, 0].tolist() == [0, 3, 4, 6, 7]
    assert s.next_observations[:, 0].tolist() == [3, 5, 5, 8, 8]  # episode end / newest stop
    assert s.discounts[:, 0].tolist() == [0.125, 0.25, 0.5, 0.25, 0.5]
    assert s.skills[:, 0].tolist() == [0, 0, 0, 1, 1]
    assert (buf.rewards == 0).all()  # reward-free: the env's reward is never stored


# -- agents ---------------------------------------------------------------------------------------
def test_registry_names_agree():
    from importlib.metadata import entry_points

    import srcp_sb3.exploration as exploration
    from srcp_gym.datasets.online import ENTRY_POINT_GROUP, online_agents, online_collector

    # srcp_gym reaches this package's one list through the entry point, not a copy.
    (ep,) = [e for e in entry_points(group=ENTRY_POINT_GROUP) if e.name == "srcp_sb3"]
    assert ep.load() is exploration
    assert tuple(EXPLORATION_AGENTS) == AGENT_NAMES and set(AGENT_NAMES) <= set(online_agents())
    assert online_collector("rnd") is exploration.collect_online
    assert all(issubclass(c, ExplorationAlgorithm) for c in EXPLORATION_AGENTS.values())
    with pytest.raises(ValueError, match="choices"):
        get_agent("nope")


def test_defaults_are_urlbs():
    base = inspect.signature(ExplorationAlgorithm.__init__).parameters
    urlb = {"learning_rate": 1e-4, "batch_size": 1024, "hidden_dim": 1024, "n_step": 3,
            "gamma": 0.99, "tau": 0.01, "stddev_schedule": 0.2, "stddev_clip": 0.3,
            "train_freq": 2, "learning_starts": 4000, "buffer_size": 1_000_000}
    assert {k: base[k].default for k in urlb} == urlb
    method = {"rnd": {"rnd_rep_dim": 512, "rnd_scale": 1.0},
              "apt": {"icm_rep_dim": 512, "knn_k": 12, "knn_avg": True, "knn_rms": False,
                      "knn_clip": 0.0},
              "proto": {"pred_dim": 128, "proj_dim": 512, "num_protos": 512, "temperature": 0.1,
                        "topk": 3, "queue_size": 2048, "encoder_target_tau": 0.05},
              "aps": {"sf_dim": 10, "update_task_every_step": 5, "knn_k": 12, "knn_rms": True,
                      "knn_avg": True, "knn_clip": 1e-4},
              "icm": {"icm_scale": 1.0},
              "diayn": {"skill_dim": 16, "update_skill_every_step": 50, "diayn_scale": 1.0},
              "smm": {"z_dim": 4, "sp_lr": 1e-3, "vae_lr": 1e-2, "vae_beta": 0.5},
              "disagreement": {"n_models": 5}}
    for name, values in method.items():
        params = inspect.signature(get_agent(name).__init__).parameters
        assert {k: params[k].default for k in values} == values, name


@pytest.mark.parametrize("name", AGENT_NAMES)
def test_learn_changes_actor_and_save_load_round_trips(name, tmp_path):
    th.manual_seed(0)
    env = SRCPEnv("walker", obs_type="states", max_episode_steps=40)
    model = tiny(name, env)
    before = [p.detach().clone() for p in model.policy.actor.parameters()]
    model.learn(150)
    assert model.num_timesteps == 150 and model._n_updates > 0
    assert model.last_logs and all(np.isfinite(v) for v in model.last_logs.values())
    assert any(not th.equal(a, b) for a, b in zip(before, model.policy.actor.parameters()))
    obs = np.random.default_rng(0).normal(size=(3, env.observation_space.shape[0]))
    action, _ = model.predict(obs.astype(np.float32), deterministic=True)
    model.save(tmp_path / "m.zip")
    loaded = get_agent(name).load(tmp_path / "m.zip", device="cpu")
    again, _ = loaded.predict(obs.astype(np.float32), deterministic=True)
    assert np.array_equal(action, again)
    for a, b in zip(model.policy.state_dict().values(), loaded.policy.state_dict().values()):
        assert th.equal(a, b)
    assert loaded.settings() == model.settings()


def test_skills_are_held_and_resampled_on_schedule():
    env = SRCPEnv("walker", obs_type="states", max_episode_steps=25)
    model = get_agent("diayn")("MlpPolicy", env, seed=1, device="cpu", skill_dim=8,
                               update_skill_every_step=10, **{**TINY, "learning_starts": 1000})
    model.learn(60)
    skills = model.replay_buffer.skills[:60, 0].argmax(1)
    # new skills only at multiples of 10 steps and at episode starts (steps 25, 50)
    starts = [0, 10, 20, 25, 30, 40, 50]
    for a, b in zip(starts, [*starts[1:], 60]):
        assert (skills[a:b] == skills[a]).all()
    assert len(set(skills.tolist())) > 1
    assert model.policy.observation_space.shape[0] == env.observation_space.shape[0] + 8


def test_aps_critic_is_successor_features():
    env = SRCPEnv("walker", obs_type="states", max_episode_steps=25)
    model = tiny("aps", env)
    critic = model.policy.critic
    assert critic.sf_dim == 4 and critic.q1[-1].out_features == 4
    skill = model.sample_skill()
    assert skill.shape == (4,) and np.linalg.norm(skill) == pytest.approx(1.0, abs=1e-6)
