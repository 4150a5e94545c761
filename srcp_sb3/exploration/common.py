"""The parts every exploration agent shares: URLB's DDPG learner as an SB3 off-policy algorithm,
its n-step replay buffer, running moments and the kNN particle reward.

A method subclasses :class:`ExplorationAlgorithm` and overrides :meth:`_make_intrinsic` (its own
networks and optimizers, a policy submodule) and :meth:`intrinsic_update` (update those networks
on a replay batch and return the intrinsic reward that replaces the environment's reward).
Skill-conditioned methods also set ``skill_dim`` and override :meth:`sample_skill`; the skill is
appended to the actor's and critic's input and stored with each transition.

Defaults are URLB's for states (``agent/ddpg.yaml``, ``pretrain.yaml``): lr 1e-4, batch 1024,
hidden 1024, n-step 3, discount 0.99, critic tau 0.01, std 0.2 (clip 0.3), an update every 2
steps, 4000 seed frames of uniform random actions, a replay buffer of 1M transitions.
"""

from __future__ import annotations

import inspect
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import TrainFreq
from stable_baselines3.common.utils import polyak_update
from torch import nn

from srcp_sb3.common.ddpg_actor import truncated_normal_action
from srcp_sb3.common.torch_utils import mlp  # noqa: F401  (the agents import it from here)

from . import functional as fn


def weight_init(module: nn.Module) -> None:
    """URLB's ``utils.weight_init``: orthogonal Linear weights, zero biases."""
    if isinstance(module, nn.Linear):
        nn.init.orthogonal_(module.weight.data)
        if module.bias is not None:
            module.bias.data.fill_(0.0)


class RunningMeanStd(nn.Module):
    """Running mean and variance of a stream of batches (URLB's ``utils.RMS``); buffers, so they
    are saved with the policy. ``count`` starts at ``epsilon`` with mean 0 and variance 1."""

    def __init__(self, shape: tuple[int, ...] = (1,), epsilon: float = 1e-4):
        super().__init__()
        self.register_buffer("mean", th.zeros(shape))
        self.register_buffer("var", th.ones(shape))
        self.register_buffer("count", th.tensor(float(epsilon), dtype=th.float64))

    @th.no_grad()
    def update(self, batch: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        mean, var, count = fn.running_moments(self.mean, self.var, float(self.count), batch)
        self.mean.copy_(mean)
        self.var.copy_(var)
        self.count.fill_(count)
        return self.mean, self.var


class ParticleReward(nn.Module):
    """APT's particle-based entropy reward over a batch of representations (URLB ``PBE``):
    kNN distances within the batch, normalised by their running mean when ``rms``."""

    def __init__(self, k: int = 12, avg: bool = True, clip: float = 0.0, rms: bool = True):
        super().__init__()
        self.k, self.avg, self.clip, self.use_rms = int(k), bool(avg), float(clip), bool(rms)
        self.rms = RunningMeanStd((1,))

    @th.no_grad()
    def forward(self, rep: th.Tensor) -> th.Tensor:
        dists = fn.knn_distances(rep, rep, min(self.k, rep.shape[0]))
        scale: th.Tensor | float = 1.0
        if self.use_rms:
            # URLB feeds the k-th distances (or all k of them when averaging) to the RMS.
            seen = dists if self.avg else dists[:, -1:]
            scale = self.rms.update(seen.reshape(-1, 1))[0]
        return fn.particle_reward(dists, self.avg, self.clip, scale)


class Actor(nn.Module):
    """URLB's state actor: Linear-LayerNorm-Tanh trunk, one ReLU layer, tanh mean."""

    def __init__(self, obs_dim: int, action_dim: int, hidden_dim: int):
        super().__init__()
        self.trunk = nn.Sequential(nn.Linear(obs_dim, hidden_dim), nn.LayerNorm(hidden_dim),
                                   nn.Tanh())
        self.policy = nn.Sequential(nn.Linear(hidden_dim, hidden_dim), nn.ReLU(),
                                    nn.Linear(hidden_dim, action_dim))
        self.apply(weight_init)

    def forward(self, obs: th.Tensor) -> th.Tensor:
        return th.tanh(self.policy(self.trunk(obs)))


class Critic(nn.Module):
    """URLB's state twin critic on ``[obs, action]``. With ``sf_dim > 0`` each head outputs
    successor features psi and Q = w . psi, w being the last ``sf_dim`` inputs of ``obs`` (APS's
    ``CriticSF``)."""

    def __init__(self, obs_dim: int, action_dim: int, hidden_dim: int, sf_dim: int = 0):
        super().__init__()
        self.sf_dim = int(sf_dim)
        out = self.sf_dim or 1
        self.trunk = nn.Sequential(nn.Linear(obs_dim + action_dim, hidden_dim),
                                   nn.LayerNorm(hidden_dim), nn.Tanh())
        self.q1 = mlp(hidden_dim, hidden_dim, out, n_hidden=1)
        self.q2 = mlp(hidden_dim, hidden_dim, out, n_hidden=1)
        self.apply(weight_init)

    def forward(self, obs: th.Tensor, action: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        h = self.trunk(th.cat([obs, action], -1))
        q1, q2 = self.q1(h), self.q2(h)
        if self.sf_dim:
            task = obs[:, -self.sf_dim:]
            q1, q2 = (task * q1).sum(-1, keepdim=True), (task * q2).sum(-1, keepdim=True)
        return q1, q2


class ExplorationPolicy(BasePolicy):
    """Actor, twin critic and its target; the method's networks are added as ``intrinsic``.

    ``observation_space`` is the actor's input: the state, then the skill for skill-conditioned
    methods. Exploration noise (``deterministic=False``) is URLB's: Gaussian of std ``stddev``
    (set by the algorithm from its schedule), actions clamped into (-1, 1).
    """

    def __init__(self, observation_space: spaces.Box, action_space: spaces.Box, lr_schedule,
                 hidden_dim: int = 1024, sf_dim: int = 0, stddev: float = 0.2):
        super().__init__(observation_space, action_space, squash_output=False)
        obs_dim, action_dim = int(observation_space.shape[0]), int(action_space.shape[0])
        self.hidden_dim, self.sf_dim, self.stddev = int(hidden_dim), int(sf_dim), float(stddev)
        lr = lr_schedule(1)
        self.actor = Actor(obs_dim, action_dim, self.hidden_dim)
        self.critic = Critic(obs_dim, action_dim, self.hidden_dim, self.sf_dim)
        self.critic_target = Critic(obs_dim, action_dim, self.hidden_dim, self.sf_dim)
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        self.actor.optimizer = th.optim.Adam(self.actor.parameters(), lr=lr)
        self.critic.optimizer = th.optim.Adam(self.critic.parameters(), lr=lr)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(hidden_dim=self.hidden_dim, sf_dim=self.sf_dim, stddev=self.stddev)
        return data

    def forward(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        return self._predict(obs, deterministic)

    def _predict(self, observation: th.Tensor, deterministic: bool = False) -> th.Tensor:
        mean = self.actor(observation.float())
        return mean if deterministic else truncated_normal_action(mean, self.stddev, None)


class ExplorationSamples(NamedTuple):
    observations: th.Tensor
    actions: th.Tensor
    next_observations: th.Tensor  # n steps later (fewer at an episode's end)
    discounts: th.Tensor  # gamma^k, 0 after a termination
    skills: th.Tensor  # (B, skill_dim), the skill the action was taken with


class NStepReplayBuffer(ReplayBuffer):
    """SB3's replay buffer sampling URLB's n-step transitions ``(s_t, a_t, s_{t+k}, gamma^k)``,
    k = ``n_steps`` or fewer where the episode ends or the newest stored step comes first, and
    storing each step's skill. Rewards are not kept: the method computes its own."""

    def __init__(self, buffer_size: int, observation_space: spaces.Space,
                 action_space: spaces.Space, device: th.device | str = "auto", n_envs: int = 1,
                 optimize_memory_usage: bool = False, handle_timeout_termination: bool = True,
                 n_steps: int = 3, gamma: float = 0.99, skill_dim: int = 0):
        if optimize_memory_usage:
            raise ValueError("NStepReplayBuffer stores next observations: "
                             "optimize_memory_usage is not supported.")
        super().__init__(buffer_size, observation_space, action_space, device, n_envs,
                         False, handle_timeout_termination)
        self.n_steps, self.gamma, self.skill_dim = int(n_steps), float(gamma), int(skill_dim)
        self.skills = np.zeros((self.buffer_size, self.n_envs, self.skill_dim), np.float32)

    def add(self, obs, next_obs, action, reward, done, infos, skills: np.ndarray | None = None
            ) -> None:
        if self.skill_dim:
            self.skills[self.pos] = np.asarray(skills, np.float32).reshape(self.n_envs, -1)
        super().add(obs, next_obs, action, np.zeros_like(reward), done, infos)

    def sample(self, batch_size: int, env=None) -> ExplorationSamples:  # type: ignore[override]
        upper = self.buffer_size if self.full else self.pos
        return self._get_samples(np.random.randint(0, upper, size=batch_size), env)

    def _get_samples(self, batch_inds: np.ndarray, env=None  # type: ignore[override]
                     ) -> ExplorationSamples:
        env_idx = np.random.randint(0, self.n_envs, size=len(batch_inds))
        newest = (self.pos - 1) % self.buffer_size
        last = batch_inds.copy()
        discounts = np.ones(len(batch_inds), np.float32)
        terminal = np.zeros(len(batch_inds), bool)
        alive = np.ones(len(batch_inds), bool)
        for k in range(self.n_steps):
            idx = (batch_inds + k) % self.buffer_size
            last[alive] = idx[alive]
            discounts[alive] *= self.gamma
            done = self.dones[idx, env_idx].astype(bool)
            timeout = self.timeouts[idx, env_idx].astype(bool)
            terminal |= alive & done & ~timeout
            alive &= ~done & (idx != newest)
        discounts[terminal] = 0.0
        data = (self.observations[batch_inds, env_idx], self.actions[batch_inds, env_idx],
                self.next_observations[last, env_idx], discounts[:, None],
                self.skills[batch_inds, env_idx])
        return ExplorationSamples(*(self.to_torch(np.asarray(x, np.float32)) for x in data))


class ExplorationAlgorithm(OffPolicyAlgorithm):
    """URLB's reward-free DDPG as an SB3 off-policy algorithm (subclass it for a method).

    ``learn()`` runs SB3's rollout loop: ``learning_starts`` steps of uniform random actions
    (URLB's seed frames), then an update every ``train_freq`` steps. The environment's reward
    is never used: transitions are stored without it and :meth:`intrinsic_update` provides the
    reward of each batch (one reward per n-step transition, as URLB).
    """

    policy_aliases = {"MlpPolicy": ExplorationPolicy}
    policy: ExplorationPolicy
    replay_buffer: NStepReplayBuffer
    #: names of the optimizers that ``_make_intrinsic`` hangs on the intrinsic module
    intrinsic_optimizers: tuple[str, ...] = ("optimizer",)
    #: resample the skill every this many steps (and at every episode start); None: per episode
    skill_every: int | None = None

    def __init__(self, policy: str | type[ExplorationPolicy] = "MlpPolicy", env=None,
                 learning_rate: float = 1e-4, buffer_size: int = 1_000_000,
                 learning_starts: int = 4000, batch_size: int = 1024, tau: float = 0.01,
                 gamma: float = 0.99, train_freq: int = 2, gradient_steps: int = 1,
                 n_step: int = 3, hidden_dim: int = 1024, stddev_schedule: float | str = 0.2,
                 stddev_clip: float = 0.3, policy_kwargs: dict[str, Any] | None = None,
                 verbose: int = 0, seed: int | None = None, device: th.device | str = "auto",
                 _init_setup_model: bool = True):
        self.n_step, self.hidden_dim = int(n_step), int(hidden_dim)
        self.stddev_schedule, self.stddev_clip = stddev_schedule, float(stddev_clip)
        fn.schedule(stddev_schedule, 0)  # fail early on a bad schedule
        self.skill_dim = getattr(self, "skill_dim", 0)
        super().__init__(policy, env, learning_rate, buffer_size=buffer_size,
                         learning_starts=learning_starts, batch_size=batch_size, tau=tau,
                         gamma=gamma, train_freq=train_freq, gradient_steps=gradient_steps,
                         policy_kwargs=policy_kwargs, verbose=verbose, device=device, seed=seed,
                         sde_support=False, supported_action_spaces=(spaces.Box,))
        self._skill_rng = np.random.default_rng(seed)
        self.last_logs: dict[str, float] = {}
        if _init_setup_model:
            self._setup_model()

    # -- hooks for a method -------------------------------------------------------------------
    def _make_intrinsic(self, obs_dim: int, action_dim: int) -> nn.Module:
        """The method's networks (with optimizers named in ``intrinsic_optimizers``)."""
        raise NotImplementedError

    def intrinsic_update(self, batch: ExplorationSamples) -> tuple[th.Tensor, dict[str, float]]:
        """Update the method's networks on ``batch``; return the (B, 1) intrinsic reward (no
        gradient) and scalar logs."""
        raise NotImplementedError

    def _policy_extra_kwargs(self) -> dict[str, Any]:
        """Extra policy settings a method needs (APS: its successor-feature critic)."""
        return {}

    def sample_skill(self) -> np.ndarray:
        """A new skill drawn from ``self._skill_rng`` (skill-conditioned methods)."""
        return np.zeros(0, np.float32)

    # -- setup ---------------------------------------------------------------------------------
    @property
    def intrinsic(self) -> nn.Module:
        return self.policy.intrinsic

    def _setup_model(self) -> None:
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        obs_dim = int(np.prod(self.observation_space.shape))
        if self.replay_buffer is None:
            self.replay_buffer = NStepReplayBuffer(
                self.buffer_size, self.observation_space, self.action_space, device=self.device,
                n_envs=self.n_envs, n_steps=self.n_step, gamma=self.gamma,
                skill_dim=self.skill_dim)
        low = np.concatenate([self.observation_space.low.reshape(-1),
                              np.full(self.skill_dim, -np.inf)]).astype(np.float32)
        policy_space = spaces.Box(low, np.full_like(low, np.inf), dtype=np.float32)
        kwargs = {"hidden_dim": self.hidden_dim,
                  "stddev": fn.schedule(self.stddev_schedule, self.num_timesteps),
                  **self._policy_extra_kwargs(), **self.policy_kwargs}
        self.policy = self.policy_class(policy_space, self.action_space, self.lr_schedule,
                                        **kwargs).to(self.device)
        self.policy.intrinsic = self._make_intrinsic(obs_dim, int(self.action_space.shape[0]))
        self.policy.to(self.device)
        self._convert_train_freq()
        if getattr(self, "_skills", None) is None:
            self._skills = np.stack([self.sample_skill() for _ in range(self.n_envs)])

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        names = ["policy", "policy.actor.optimizer", "policy.critic.optimizer"]
        names += [f"policy.intrinsic.{name}" for name in self.intrinsic_optimizers]
        return names, []

    def settings(self) -> dict[str, Any]:
        """Every constructor setting of this agent (for ``collect.json``)."""
        out: dict[str, Any] = {}
        for klass in reversed(type(self).__mro__):
            if "__init__" not in vars(klass) or not issubclass(klass, ExplorationAlgorithm):
                continue
            for name in inspect.signature(klass.__init__).parameters:
                if name in ("self", "policy", "env", "verbose", "device", "_init_setup_model",
                            "kwargs") or not hasattr(self, name):
                    continue
                value = getattr(self, name)
                out[name] = value.frequency if isinstance(value, TrainFreq) else value
        return out

    # -- acting ---------------------------------------------------------------------------------
    def _policy_input(self, obs: np.ndarray) -> np.ndarray:
        if not self.skill_dim:
            return obs
        obs = np.asarray(obs, np.float32)
        if obs.ndim == 2 and len(obs) == len(self._skills):
            skills = self._skills
        else:  # a single observation or another batch: env 0's current skill for all
            skills = np.broadcast_to(self._skills[0], obs.shape[:-1] + self._skills.shape[1:])
        return np.concatenate([obs, skills], -1)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False):
        """SB3's ``predict``; skill-conditioned methods act with their current skill unless the
        observation already ends with one."""
        width = int(np.prod(self.observation_space.shape))
        if self.skill_dim and np.shape(observation)[-1] == width:
            observation = self._policy_input(observation)
        return self.policy.predict(observation, state, episode_start, deterministic)

    def _sample_action(self, learning_starts: int, action_noise=None, n_envs: int = 1
                       ) -> tuple[np.ndarray, np.ndarray]:
        if self.skill_dim and self.skill_every and self.num_timesteps % self.skill_every == 0:
            self._skills = np.stack([self.sample_skill() for _ in range(n_envs)])
        self.policy.stddev = fn.schedule(self.stddev_schedule, self.num_timesteps)
        if self.num_timesteps < learning_starts:
            action = np.array([self.action_space.sample() for _ in range(n_envs)])
        else:
            action, _ = self.policy.predict(self._policy_input(self._last_obs),
                                            deterministic=False)
        buffer_action = self.policy.scale_action(action)
        return self.policy.unscale_action(buffer_action), buffer_action

    def _store_transition(self, replay_buffer, buffer_action, new_obs, reward, dones, infos
                          ) -> None:
        next_obs = np.array(new_obs, copy=True)
        for i, done in enumerate(dones):
            if done and infos[i].get("terminal_observation") is not None:
                next_obs[i] = infos[i]["terminal_observation"]
        # Reward-free: the environment's reward is dropped here, never stored.
        replay_buffer.add(self._last_obs, next_obs, buffer_action, np.zeros_like(reward), dones,
                          infos, skills=self._skills)
        self._last_obs = new_obs
        if self.skill_dim:
            for i, done in enumerate(dones):
                if done:  # URLB's init_meta at every reset
                    self._skills[i] = self.sample_skill()

    # -- learning --------------------------------------------------------------------------------
    @staticmethod
    def _step(optimizer: th.optim.Optimizer, loss: th.Tensor, name: str) -> float:
        """Check the loss is finite, then zero_grad, backward and step."""
        value = float(loss.detach())
        if not np.isfinite(value):
            raise FloatingPointError(f"{name} is {value}; lower the learning rate or check the "
                                     "observations.")
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        return value

    def train(self, gradient_steps: int, batch_size: int = 1024) -> None:
        self.policy.set_training_mode(True)
        actor, critic = self.policy.actor, self.policy.critic
        logs: dict[str, list[float]] = {}
        for _ in range(gradient_steps):
            batch = self.replay_buffer.sample(batch_size)
            reward, method_logs = self.intrinsic_update(batch)
            reward = reward.detach()
            obs = th.cat([batch.observations, batch.skills], -1)
            next_obs = th.cat([batch.next_observations, batch.skills], -1)
            std = fn.schedule(self.stddev_schedule, self.num_timesteps)
            with th.no_grad():
                next_action = truncated_normal_action(actor(next_obs), std, self.stddev_clip)
                target = fn.td_target(reward, batch.discounts,
                                      *self.policy.critic_target(next_obs, next_action))
            critic_loss = fn.twin_critic_loss(*critic(obs, batch.actions), target)
            critic_value = self._step(critic.optimizer, critic_loss, "critic loss")
            action = truncated_normal_action(actor(obs), std, self.stddev_clip)
            actor_loss = -th.min(*critic(obs, action)).mean()
            actor_value = self._step(actor.optimizer, actor_loss, "actor loss")
            polyak_update(critic.parameters(), self.policy.critic_target.parameters(), self.tau)
            self._n_updates += 1
            step_logs = {"critic_loss": critic_value, "actor_loss": actor_value,
                         "intrinsic_reward": float(reward.mean()), **method_logs}
            for key, value in step_logs.items():
                logs.setdefault(key, []).append(value)
        self.last_logs = {k: float(np.mean(v)) for k, v in logs.items()}
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        for key, value in self.last_logs.items():
            self.logger.record(f"train/{key}", value)
