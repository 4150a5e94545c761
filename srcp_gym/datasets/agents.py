"""Collection agents: the plug-in interface and the built-in reward-free policies.

An agent is any class with ``__init__(action_dim, obs_dim, **options)``,
``begin_episode(rng)`` and ``act(observation, step) -> action in [-1, 1]``, optionally
``observe(observation, action, next_observation)`` (called after every step, for agents that
learn while collecting, e.g. ExORL's RND, APT, Proto, APS). Register one with
:func:`register_agent` or name it as ``"package.module:ClassName"``.

Built-in agents draw all their randomness from the per-episode Generator given to
``begin_episode``, so a collection is reproducible whatever the number of workers. (A learning
agent is reproducible only with one worker, since each worker then learns on its own.)
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np


class Agent(Protocol):
    def begin_episode(self, rng: np.random.Generator) -> None: ...

    def act(self, observation: np.ndarray, step: int) -> np.ndarray: ...


class RandomAgent:
    """Uniform random actions in [-1, 1]^A (ExORL's ``random`` data)."""

    def __init__(self, action_dim: int, obs_dim: int):
        self.action_dim = int(action_dim)
        self._rng = np.random.default_rng(0)

    def begin_episode(self, rng: np.random.Generator) -> None:
        self._rng = rng

    def act(self, observation: np.ndarray, step: int) -> np.ndarray:
        return self._rng.uniform(-1.0, 1.0, self.action_dim).astype(np.float32)


class RandomSkillAgent:
    """One random skill per episode, held for the whole episode.

    With probability ``p_linear`` the skill is a random linear feedback policy
    ``tanh(W s + b)`` on the state; otherwise a smooth open-loop pattern: per action dimension
    a bias plus ``n_waves`` sinusoids with log-uniform periods in ``periods`` steps and random
    phases. Gaussian noise of scale ``noise`` is added; actions are clipped to [-1, 1].
    """

    def __init__(self, action_dim: int, obs_dim: int, p_linear: float = 0.5, n_waves: int = 3,
                 periods: tuple[float, float] = (8.0, 200.0), gain: float = 1.0,
                 noise: float = 0.1):
        self.action_dim, self.obs_dim = int(action_dim), int(obs_dim)
        self.p_linear, self.n_waves, self.periods = float(p_linear), int(n_waves), periods
        self.gain, self.noise = float(gain), float(noise)
        self._rng = np.random.default_rng(0)
        self.kind = "sine"

    def begin_episode(self, rng: np.random.Generator) -> None:
        self._rng = rng
        a, k = self.action_dim, self.n_waves
        self.kind = "linear" if rng.random() < self.p_linear else "sine"
        if self.kind == "linear":
            self._w = rng.normal(0.0, self.gain / np.sqrt(max(self.obs_dim, 1)),
                                 (a, self.obs_dim))
            self._b = rng.normal(0.0, 0.3, a)
        else:
            lo, hi = np.log(self.periods[0]), np.log(self.periods[1])
            self._freq = 2 * np.pi / np.exp(rng.uniform(lo, hi, (a, k)))
            self._phase = rng.uniform(0.0, 2 * np.pi, (a, k))
            amp = rng.uniform(0.0, 1.0, (a, k))
            self._amp = amp / amp.sum(axis=1, keepdims=True)
            self._bias = rng.uniform(-0.3, 0.3, a)

    def act(self, observation: np.ndarray, step: int) -> np.ndarray:
        if self.kind == "linear":
            obs = np.nan_to_num(np.asarray(observation, np.float64).reshape(-1))
            action = np.tanh(self._w @ obs + self._b)
        else:
            action = self._bias + (self._amp * np.sin(self._freq * step + self._phase)).sum(1)
        if self.noise > 0:
            action = action + self._rng.normal(0.0, self.noise, self.action_dim)
        return np.clip(action, -1.0, 1.0).astype(np.float32)


AgentFactory = Callable[..., Any]
AGENTS: dict[str, AgentFactory] = {"random": RandomAgent, "random_skill": RandomSkillAgent}


def register_agent(name: str, factory: AgentFactory) -> None:
    """Make ``srcp collect --agent NAME`` build agents with ``factory(action_dim, obs_dim,
    **options)`` (spawned workers import the module that registers it only if it is named
    ``module:attr``; a registry entry made at run time is seen by ``workers=0`` only)."""
    AGENTS[name] = factory


def import_agent(spec: str) -> Any:
    """The object named by ``"package.module:attr"`` (imported: it runs that module's code)."""
    module, _, attr = spec.partition(":")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"Cannot import agent {spec!r}: {exc}") from exc


def resolve_agent(spec: str) -> AgentFactory:
    if spec in AGENTS:
        return AGENTS[spec]
    if ":" in spec:
        factory = import_agent(spec)
        if not callable(factory):
            raise ValueError(f"Agent {spec!r} is a {type(factory).__name__}, not a class: name "
                             "a class as 'package.module:ClassName'.")
        return factory
    raise ValueError(f"Unknown agent {spec!r}; built-in agents are {sorted(AGENTS)}, or name a "
                     "class as 'package.module:ClassName'.")


def make_agent(spec: str, action_dim: int, obs_dim: int, **options) -> Any:
    agent = resolve_agent(spec)(action_dim, obs_dim, **options)
    for method in ("begin_episode", "act"):
        if not callable(getattr(agent, method, None)):
            raise TypeError(f"Agent {spec!r} has no {method}() method.")
    return agent
