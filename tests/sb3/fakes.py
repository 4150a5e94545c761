"""A small in-memory stand-in for ``srcp_gym.datasets.OfflineDataset``.

It is collected by stepping a real srcp_gym env with random actions (each held for
``hold`` steps so the random walk explores) and keeps ``info["task_rewards"]`` of
every step, so it can be relabelled for any task of the domain.
"""

from __future__ import annotations

import contextlib
import copy
import functools

import gymnasium as gym
import numpy as np
import torch

import srcp_gym  # noqa: F401  (registers the SRCP/* ids)
from srcp_gym.datasets.sampler import EpisodeIndex


class FakeDataset:
    """Implements the OfflineDataset interface on arrays collected from an env."""

    def __init__(
        self,
        env_id: str,
        n_episodes: int = 4,
        episode_len: int = 50,
        seed: int = 0,
        hold: int = 1,
        **env_kwargs,
    ) -> None:
        env = gym.make(env_id, max_episode_steps=episode_len, **env_kwargs)
        base = env.unwrapped
        self.domain: str = base.domain.name
        self.obs_type: str = base.obs_type
        self.action_dim: int = int(env.action_space.shape[0])
        self.frame_stack: int = base.frame_stack if self.obs_type == "pixels" else 1
        self.render_settings = base.render_settings if self.obs_type == "pixels" else None
        self.observation_shape: tuple = tuple(env.observation_space.shape)
        self.tasks = tuple(base.domain.tasks)
        rng = np.random.default_rng(seed)
        obs, actions, rewards = [], [], []
        for ep in range(n_episodes):
            o, _ = env.reset(seed=seed * 1000 + ep)
            ep_obs, ep_act, ep_rew = [o], [], []
            a = rng.uniform(-1, 1, self.action_dim).astype(np.float32)
            for t in range(episode_len):
                if t % hold == 0:
                    a = rng.uniform(-1, 1, self.action_dim).astype(np.float32)
                o, _, _, _, info = env.step(a)
                ep_obs.append(o)
                ep_act.append(a)
                ep_rew.append([info["task_rewards"][k] for k in self.tasks])
            obs.append(ep_obs)
            actions.append(ep_act)
            rewards.append(ep_rew)
        env.close()
        self._obs = np.asarray(obs)  # (E, T+1, *shape)
        self._actions = np.asarray(actions, dtype=np.float32)  # (E, T, A)
        self._rewards = np.asarray(rewards, dtype=np.float32)  # (E, T, n_tasks)
        self.n_episodes = n_episodes
        self.episode_len = episode_len
        self.n_transitions = n_episodes * episode_len

    # ----- the interface ------------------------------------------------------------
    def _obs_at(self, ep: np.ndarray, t: np.ndarray) -> np.ndarray:
        return self._obs[ep, t]

    def sample(
        self,
        batch_size: int,
        rng: np.random.Generator,
        p_randomgoal: float = 0.375,
        future_discount: float = 0.99,
        *,
        action_horizon: int | None = None,
        negative_window: int | None = None,
    ) -> dict[str, np.ndarray]:
        k = action_horizon
        if k is not None and k > self.episode_len:
            raise ValueError(f"action_horizon={k} needs episodes of at least {k} transitions")
        if negative_window is not None and k is None:
            raise ValueError("negative_window needs action_horizon")
        ep = rng.integers(self.n_episodes, size=batch_size)
        t = rng.integers(self.episode_len if k is None else self.episode_len - k + 1,
                         size=batch_size)
        offset = rng.geometric(1.0 - future_discount, size=batch_size)
        future_t = np.minimum(t + offset, self.episode_len)
        future = self._obs_at(ep, future_t)
        rand_ep = rng.integers(self.n_episodes, size=batch_size)
        rand_t = rng.integers(self.episode_len + 1, size=batch_size)
        use_random = rng.random(batch_size) < p_randomgoal
        goal = np.where(
            use_random.reshape((-1,) + (1,) * len(self.observation_shape)),
            self._obs_at(rand_ep, rand_t),
            future,
        )
        batch = {
            "obs": self._obs_at(ep, t),
            "action": self._actions[ep, t],
            "next_obs": self._obs_at(ep, t + 1),
            "discount": np.ones(batch_size, dtype=np.float32),
            "future_obs": future,
            "goal": goal,
        }
        if k is not None:
            batch["action_seq"] = self._actions[ep[:, None], t[:, None] + np.arange(k)]
            batch["obs_k"] = self._obs_at(ep, t + k)
        if negative_window is not None:
            zero = np.zeros_like(t)
            neg = EpisodeIndex.window_rows(t + k, zero, zero + self.episode_len,
                                           negative_window, rng)
            batch["negative_obs"] = self._obs_at(ep, neg)
        return batch

    def _task_index(self, task: str) -> int:
        if task not in self.tasks:
            raise ValueError(f"unknown task {task!r} for {self.domain}; tasks: {self.tasks}")
        return self.tasks.index(task)

    def relabel(self, task: str) -> np.ndarray:
        return self._rewards[:, :, self._task_index(task)].reshape(-1)

    def sample_labelled(self, n: int, task: str, rng: np.random.Generator) -> dict:
        k = self._task_index(task)
        idx = rng.choice(self.n_transitions, size=min(n, self.n_transitions), replace=False)
        ep, t = np.divmod(idx, self.episode_len)
        return {
            "obs": self._obs_at(ep, t),
            "next_obs": self._obs_at(ep, t + 1),
            "action": self._actions[ep, t],
            "reward": self._rewards[ep, t, k],
        }

    def check_env(self, env) -> None:
        if int(np.prod(env.action_space.shape)) != self.action_dim:
            raise ValueError(
                f"dataset action_dim {self.action_dim} != env action space {env.action_space}"
            )
        if tuple(env.observation_space.shape) != self.observation_shape:
            raise ValueError(
                f"dataset observations {self.observation_shape} != {env.observation_space}"
            )
        domain = getattr(env.unwrapped, "domain", None)
        if domain is not None and domain.name != self.domain:
            raise ValueError(f"dataset domain {self.domain} != env domain {domain.name}")


class NaNDataset:
    """Wraps a state dataset and puts a NaN into every sampled batch's ``obs``."""

    def __init__(self, base: FakeDataset) -> None:
        self._base = base

    def __getattr__(self, name):
        return getattr(self._base, name)

    def sample(self, batch_size, rng, p_randomgoal=0.375, future_discount=0.99, **kwargs):
        batch = self._base.sample(batch_size, rng, p_randomgoal, future_discount, **kwargs)
        batch["obs"] = batch["obs"].copy()
        batch["obs"][0, 0] = np.nan
        return batch


class DatasetWrapper(gym.Wrapper):
    """Carries a dataset the way srcp_gym's env does: ``env.get_wrapper_attr("dataset")``."""

    def __init__(self, env: gym.Env, dataset) -> None:
        super().__init__(env)
        self.dataset = dataset


PIXEL_ID = "SRCP/PointMassMazePixels-v0"
STATE_ID = "SRCP/PointMassMazeStates-v0"
PIXEL_KWARGS = {"image_size": 32, "render_quality": "fast"}


@functools.cache
def tiny_pixel_dataset() -> FakeDataset:
    return FakeDataset(PIXEL_ID, n_episodes=2, episode_len=30, seed=0, hold=5, **PIXEL_KWARGS)


@functools.cache
def synthetic_pixel_dataset() -> FakeDataset:
    """``tiny_pixel_dataset`` with frames and actions drawn by numpy's PCG64: the same bytes
    on every machine, whatever renders the env."""
    ds = copy.copy(tiny_pixel_dataset())
    rng = np.random.default_rng(0)
    ds._obs = rng.integers(0, 256, ds._obs.shape, dtype=np.uint8)
    ds._actions = rng.uniform(-1, 1, ds._actions.shape).astype(np.float32)
    return ds


@functools.cache
def tiny_state_dataset() -> FakeDataset:
    return FakeDataset(STATE_ID, n_episodes=4, episode_len=50, seed=0, hold=5)


def make_env(kind: str = "states", dataset=None, **kwargs) -> gym.Env:
    """A point-mass env of ``kind`` ("pixels" | "states") carrying the tiny dataset."""
    if kind == "pixels":
        env = gym.make(PIXEL_ID, max_episode_steps=30, **{**PIXEL_KWARGS, **kwargs})
        ds = tiny_pixel_dataset() if dataset is None else dataset
    else:
        env = gym.make(STATE_ID, max_episode_steps=50, **kwargs)
        ds = tiny_state_dataset() if dataset is None else dataset
    return DatasetWrapper(env, ds)


#: Tiny networks for fast CPU tests.
TINY_POLICY = dict(
    repr_dim=16,
    n_filters=4,
    encoder_hidden_dim=32,
    icm_hidden_dim=32,
    taco_hidden_dim=32,
    sf_hidden_dim=32,
    sf_embed_dim=16,
    phi_hidden_dim=32,
    backward_hidden_dim=32,
    actor_hidden_dim=32,
    actor_embed_dim=16,
    t_dim=8,
)
TINY_ALGO = dict(z_dim=8, batch_size=16, inference_samples=200)


@contextlib.contextmanager
def float64_default():
    """Build and train in float64: float32 results differ between CPU families (AVX2 and
    AVX-512 kernels, float32 ``randn``'s AVX2 path, the orthogonal init's QR), float64's do
    not, so numbers recorded on one CPU hold on another."""
    before = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    try:
        yield
    finally:
        torch.set_default_dtype(before)
