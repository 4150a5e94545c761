"""The domain interface: a physics model, its start states and the rewards of all its tasks."""

from __future__ import annotations

import contextlib
from collections import OrderedDict
from collections.abc import Mapping

import numpy as np

from ..domain_specs import SPECS


@contextlib.contextmanager
def quiet_absl():
    """Silence absl warnings raised while compiling dm_control's own models."""
    from absl import logging

    level = logging.get_verbosity()
    logging.set_verbosity(logging.ERROR)
    try:
        yield
    finally:
        logging.set_verbosity(level)


def at_least(value: float, bound: float, margin: float, value_at_margin: float = 0.0,
             sigmoid: str = "linear") -> float:
    """``tolerance(value, (bound, inf), margin, value_at_margin, sigmoid)`` as a float."""
    from dm_control.utils import rewards

    return float(rewards.tolerance(value, bounds=(bound, float("inf")), margin=margin,
                                   value_at_margin=value_at_margin, sigmoid=sigmoid))


def flatten_observation(obs: Mapping[str, np.ndarray]) -> np.ndarray:
    """Flatten a dm_control observation dict in key order, as dm_control's `flatten_observation`."""
    parts = [np.asarray(v, dtype=np.float32).ravel() for v in obs.values()]
    return np.concatenate(parts) if parts else np.zeros(0, np.float32)


class Domain:
    """One ExORL/URLB domain. Subclasses build `self.physics` and define the task rewards.

    Rewards of *every* task are computed from the current physics state, which is what makes
    reward-free data relabellable.
    """

    name: str = ""
    camera_id: int | str = 0
    goal_radius: float | None = None  # set by domains with goal states (goal-reaching tasks)
    # Each subclass reads these from SPECS[name], the table registration reads too.
    tasks: tuple[str, ...] = ()
    time_limit: float = 0.0
    control_timestep: float = 0.0

    def __init__(self, task: str):
        if task not in self.tasks:
            raise ValueError(
                f"Unknown task {task!r} for domain {self.name!r}; "
                f"valid tasks are {list(self.tasks)}."
            )
        self.task = task
        self.physics = self.make_physics()
        self.n_sub_steps = max(1, round(self.control_timestep / self.physics.model.opt.timestep))

    # -- to implement -------------------------------------------------------------------------
    @classmethod
    def model_source(cls, task: str) -> tuple[str | bytes, Mapping[str, bytes]]:
        """The MJCF XML and assets (file name -> bytes) ``task``'s physics is compiled from;
        :func:`~srcp_gym.domains.model_hash` hashes them, so a changed model is noticed."""
        raise NotImplementedError

    def make_physics(self):
        raise NotImplementedError

    def initialize_episode(self, random: np.random.RandomState) -> None:
        """Sample the start state of an episode into `self.physics`."""
        raise NotImplementedError

    def observation_dict(self) -> OrderedDict:
        raise NotImplementedError

    def task_rewards(self, physics=None) -> dict[str, float]:
        """Rewards of all tasks of the domain at the (given or current) physics state."""
        raise NotImplementedError

    def goal_state(self, task: str) -> np.ndarray:
        """Physics state at ``task``'s goal, for goal-reaching evaluation."""
        raise ValueError(
            f"Domain {self.name!r} has no goal states; goal-reaching evaluation is defined for "
            "point_mass_maze. Use the reward-based (default) protocol."
        )

    def goal_distances(self, physics=None) -> dict[str, float] | None:
        """Distance to the goal of every task, for domains with goal states."""
        return None

    # -- shared -------------------------------------------------------------------------------
    @classmethod
    def steps_per_episode(cls) -> int:
        """Control steps of one episode, from the class (no physics is built)."""
        return SPECS[cls.name].steps_per_episode

    @property
    def episode_steps(self) -> int:
        return self.steps_per_episode()

    @property
    def action_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        model = self.physics.model
        lo, hi = model.actuator_ctrlrange.T.astype(np.float64)
        limited = model.actuator_ctrllimited.astype(bool)
        return np.where(limited, lo, -1.0), np.where(limited, hi, 1.0)

    @property
    def action_dim(self) -> int:
        return int(self.physics.model.nu)

    def reset(self, random: np.random.RandomState) -> None:
        with self.physics.reset_context():
            self.initialize_episode(random)

    def step(self, control: np.ndarray) -> None:
        """Apply a control (already in actuator units) for one control timestep."""
        self.physics.set_control(control)
        self.physics.step(self.n_sub_steps)

    def observation(self) -> np.ndarray:
        return flatten_observation(self.observation_dict())

    def get_state(self) -> np.ndarray:
        return np.asarray(self.physics.get_state(), dtype=np.float64).copy()

    def set_state(self, state: np.ndarray) -> None:
        state = np.asarray(state, dtype=np.float64)
        expected = self.get_state().shape
        if state.shape != expected:
            raise ValueError(
                f"Physics state for {self.name!r} must have shape {expected}, got {state.shape}."
            )
        with self.physics.reset_context():
            self.physics.set_state(state)

    def reward(self) -> float:
        return self.task_rewards()[self.task]
