"""Learning actually happens: after a short offline ``learn`` on random-action point-mass
data, the skill inferred for a task beats random skills on that task.

The task is a dense reward of the state, ``r = 1 + x − y`` ("head for the bottom-right
of the maze"), given to ``infer_skill(rewards=..., obs=...)`` like any labelled data.
The env's own reach tasks are a poor fit for a short test: their reward is a small bump
in the middle of a room, and a fixed linear skill (z·φ) is maximised at the edge of the
data, so a barely trained agent overshoots the target (docs/design.md §4: skills are linear in φ).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from fakes import STATE_ID, DatasetWrapper, FakeDataset, float64_default

from srcp_sb3 import SRCP

EPISODE = 100  # env steps of 5 physics steps each
N_EVAL = 4  # episodes per skill
N_RANDOM = 6  # random skills


def task_reward(obs: np.ndarray) -> np.ndarray:
    return 1.0 + obs[..., 0] - obs[..., 1]


def evaluate(model: SRCP, skills: np.ndarray) -> np.ndarray:
    """Mean return of each skill over N_EVAL episodes, all run as one batch."""
    envs = [
        gym.make(STATE_ID, max_episode_steps=EPISODE, action_repeat=5)
        for _ in range(len(skills) * N_EVAL)
    ]
    model.policy.set_skill(np.repeat(skills, N_EVAL, axis=0))  # one skill row per env
    obs = np.stack([e.reset(seed=1000 + i % N_EVAL)[0] for i, e in enumerate(envs)])
    ret = np.zeros(len(envs))
    for _ in range(EPISODE):
        actions, _ = model.predict(obs)
        for i, env in enumerate(envs):
            obs[i] = env.step(actions[i])[0]
        ret += task_reward(obs)
    return ret.reshape(len(skills), N_EVAL).mean(axis=1)


@pytest.mark.slow
def test_inferred_skill_beats_random_skills():
    """In float64, so that the outcome is the same on every CPU family: in float32 this
    short run learned a skill that passed on a Xeon and failed on an AVX2 EPYC."""
    with float64_default():
        _inferred_skill_beats_random_skills()


def _inferred_skill_beats_random_skills():
    data = FakeDataset(STATE_ID, n_episodes=60, episode_len=EPISODE, seed=0, hold=3,
                       action_repeat=5)
    env = DatasetWrapper(gym.make(STATE_ID, max_episode_steps=EPISODE, action_repeat=5), data)
    h = 64
    model = SRCP(
        "MlpPolicy", env, seed=0, z_dim=16, batch_size=128,
        learning_rate=1e-3, tau=0.05, phi_tau=0.02,  # faster than the pixel defaults
        policy_kwargs=dict(repr_dim=64, encoder_hidden_dim=h, icm_hidden_dim=h,
                           sf_hidden_dim=h, sf_embed_dim=h // 2, phi_hidden_dim=h,
                           actor_hidden_dim=h, actor_embed_dim=h // 2, t_dim=16),
    )
    model.learn(1500, log_interval=0)
    assert all(np.isfinite(v) for v in model.last_losses.values())

    labelled = data.sample_labelled(data.n_transitions, "reach_top_left", np.random.default_rng(0))
    z = model.infer_skill(rewards=task_reward(labelled["next_obs"]), obs=labelled["next_obs"])
    rng = np.random.default_rng(7)
    random_z = rng.normal(size=(N_RANDOM, 16))
    random_z *= 4.0 / np.linalg.norm(random_z, axis=1, keepdims=True)
    returns = evaluate(model, np.concatenate([z[None], random_z]))
    inferred, random_mean = returns[0], returns[1:].mean()
    print(f"inferred skill {inferred:.1f}, random skills {np.round(returns[1:], 1)}")
    assert inferred > 1.15 * random_mean, (inferred, returns[1:])


def test_the_progress_bar_shows_the_mean_loss_of_its_window():
    """One step's loss jumps around; the bar shows the window's mean, as the log table
    averages over its interval, and says so in its label."""
    from types import SimpleNamespace

    from srcp_sb3.common.callbacks import OfflineProgressBarCallback

    cb = OfflineProgressBarCallback(postfix_every=4)
    cb.model = SimpleNamespace(num_timesteps=0, last_losses={})
    cb.locals = {"total_timesteps": 9}
    cb._on_training_start()
    shown = []
    for value in range(1, 10):  # the mean so far, then of the last 4 steps
        cb.model.last_losses = {"rep_loss": float(value), "q": -value}
        cb.on_step()
        shown.append(cb.pbar.postfix)
    assert shown[:3] == ["rep_loss=1", "rep_loss=1.5", "rep_loss=2"]
    assert shown[-1] == "rep_loss=7.5"  # q is not a loss
    assert "mean of the last 4 steps" in cb.pbar.desc
    cb._on_training_end()
