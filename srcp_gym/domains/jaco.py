"""Jaco: URLB's four fixed-target reaching tasks, built from dm_control.manipulation.shared."""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
from dm_control import composer
from dm_control.manipulation import reach
from dm_control.manipulation.shared import arenas, cameras, observations, robots
from dm_control.utils import rewards

from ..domain_specs import SPECS
from .base import Domain

# Keyed by the task names of SPECS (top left, top right, bottom left, bottom right).
TARGETS = dict(zip(SPECS["jaco"].tasks, [(-0.09, 0.09, 0.001), (0.09, 0.09, 0.001),
                                         (-0.09, -0.09, 0.001), (0.09, -0.09, 0.001)],
                   strict=True))
TARGET_RADIUS = 0.05


class _FixedTargetReach(reach.Reach):
    """dm_control's site-reach task with the target pinned to one of URLB's four corners."""

    def __init__(self, target: tuple[float, float, float]):
        obs = observations.PERFECT_FEATURES
        super().__init__(
            arena=arenas.Standard(),
            arm=robots.make_arm(obs_settings=obs),
            hand=robots.make_hand(obs_settings=obs),
            prop=None,
            obs_settings=obs,
            workspace=reach._SITE_WORKSPACE,  # noqa: SLF001 - the workspace docs/design.md §2 names
            control_timestep=SPECS["jaco"].control_timestep,
        )
        self._fixed_target = np.asarray(target)
        # Camera observables would render every step; the env renders its own frames.
        for obs_name in list(self._task_observables):
            if obs_name.startswith(cameras.FRONT_CLOSE.name):
                self._task_observables[obs_name].enabled = False

    def initialize_episode(self, physics, random_state):
        self._hand.set_grasp(physics, close_factors=random_state.uniform())
        self._tcp_initializer(physics, random_state)
        physics.bind(self._target).pos = self._fixed_target

    @property
    def tcp(self):
        return self._hand.tool_center_point


class Jaco(Domain):
    name = "jaco"
    tasks, time_limit, control_timestep = SPECS[name]
    camera_id = cameras.FRONT_CLOSE.name

    @classmethod
    def model_source(cls, task: str):
        # Composer compiles the task's MJCF model (and its meshes) into the physics.
        model = _FixedTargetReach(TARGETS[task]).root_entity.mjcf_model
        return model.to_xml_string(), model.get_assets()

    def make_physics(self):
        self._random = np.random.RandomState(0)
        self._task = _FixedTargetReach(TARGETS[self.task])
        self._env = composer.Environment(
            self._task, time_limit=float("inf"), random_state=self._random,
            strip_singleton_obs_buffer_dim=True, recompile_mjcf_every_episode=False,
        )
        spec = self._env.action_spec()
        self._bounds = (spec.minimum.astype(np.float64), spec.maximum.astype(np.float64))
        self._obs = self._env.reset().observation
        return self._env.physics

    @property
    def action_bounds(self):
        return self._bounds

    @property
    def action_dim(self) -> int:
        return int(self._bounds[0].shape[0])

    def reset(self, random) -> None:
        # Composer draws from the RandomState it was built with: reseed it in place.
        self._random.set_state(random.get_state())
        self._obs = self._env.reset().observation

    def step(self, control) -> None:
        self._obs = self._env.step(control).observation

    def observation_dict(self) -> OrderedDict:
        return OrderedDict((k, v) for k, v in self._obs.items() if not k.startswith("front"))

    def task_rewards(self, physics=None) -> dict[str, float]:
        p = physics or self.physics
        tcp = p.bind(self._task.tcp).xpos
        return {
            t: float(
                rewards.tolerance(
                    np.linalg.norm(tcp - np.asarray(xyz)), bounds=(0, TARGET_RADIUS),
                    margin=TARGET_RADIUS, sigmoid="gaussian",
                )
            )
            for t, xyz in TARGETS.items()
        }
