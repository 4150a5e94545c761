"""Quadruped: the suite's walk and run, plus URLB's stand and jump."""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
from dm_control.suite import common
from dm_control.suite import quadruped as suite_quadruped

from ..domain_specs import SPECS
from .base import Domain, at_least

TIME_LIMIT = SPECS["quadruped"].time_limit
WALK_SPEED, RUN_SPEED = 0.5, 5.0
JUMP_HEIGHT = 1.0
# The suite sizes the floor by how far the task travels in an episode.
FLOOR_SIZE = {
    "stand": TIME_LIMIT * WALK_SPEED,
    "walk": TIME_LIMIT * WALK_SPEED,
    "run": TIME_LIMIT * RUN_SPEED,
    "jump": TIME_LIMIT * WALK_SPEED,
}


def upright_reward(physics) -> float:
    return at_least(physics.torso_upright(), 1.0, 2.0)


class Quadruped(Domain):
    name = "quadruped"
    tasks, time_limit, control_timestep = SPECS[name]
    camera_id = 2

    @classmethod
    def model_source(cls, task: str):
        return suite_quadruped.make_model(floor_size=FLOOR_SIZE[task]), common.ASSETS

    def make_physics(self):
        return suite_quadruped.Physics.from_xml_string(*self.model_source(self.task))

    def initialize_episode(self, random) -> None:
        orientation = random.randn(4)
        orientation /= np.linalg.norm(orientation)
        suite_quadruped._find_non_contacting_height(self.physics, orientation)  # noqa: SLF001

    def observation_dict(self) -> OrderedDict:
        p = self.physics
        return OrderedDict(
            egocentric_state=p.egocentric_state(),
            torso_velocity=p.torso_velocity(),
            torso_upright=p.torso_upright(),
            imu=p.imu(),
            force_torque=p.force_torque(),
        )

    def task_rewards(self, physics=None) -> dict[str, float]:
        p = physics or self.physics
        upright = upright_reward(p)
        vx = p.torso_velocity()[0]
        com_height = p.named.data.sensordata["center_of_mass"][2]
        return {
            "stand": upright,
            "walk": upright * at_least(vx, WALK_SPEED, WALK_SPEED, 0.5),
            "run": upright * at_least(vx, RUN_SPEED, RUN_SPEED, 0.5),
            "jump": upright * at_least(com_height, JUMP_HEIGHT, JUMP_HEIGHT, 0.5),
        }
