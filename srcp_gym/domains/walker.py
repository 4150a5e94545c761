"""Walker: the suite's planar walker with stand, walk, run and the URLB flip task."""

from __future__ import annotations

from collections import OrderedDict

from dm_control.suite import walker as suite_walker
from dm_control.suite.utils import randomizers

from ..domain_specs import SPECS
from .base import Domain, at_least

STAND_HEIGHT = 1.2
WALK_SPEED, RUN_SPEED, SPIN_SPEED = 1.0, 8.0, 5.0


def stand_reward(physics) -> float:
    standing = at_least(physics.torso_height(), STAND_HEIGHT, STAND_HEIGHT / 2, 0.1, "gaussian")
    upright = (1 + physics.torso_upright()) / 2
    return float((3 * standing + upright) / 4)


class Walker(Domain):
    name = "walker"
    tasks, time_limit, control_timestep = SPECS[name]
    camera_id = 0

    @classmethod
    def model_source(cls, task: str):
        return suite_walker.get_model_and_assets()

    def make_physics(self):
        return suite_walker.Physics.from_xml_string(*self.model_source(self.task))

    def initialize_episode(self, random) -> None:
        randomizers.randomize_limited_and_rotational_joints(self.physics, random)

    def observation_dict(self) -> OrderedDict:
        p = self.physics
        return OrderedDict(
            orientations=p.orientations(), height=p.torso_height(), velocity=p.velocity()
        )

    def task_rewards(self, physics=None) -> dict[str, float]:
        p = physics or self.physics
        stand = stand_reward(p)
        vx = p.horizontal_velocity()
        angmom = p.named.data.subtree_angmom["torso"][1]
        return {
            "stand": stand,
            "walk": stand * (5 * at_least(vx, WALK_SPEED, WALK_SPEED / 2, 0.5) + 1) / 6,
            "run": stand * (5 * at_least(vx, RUN_SPEED, RUN_SPEED / 2, 0.5) + 1) / 6,
            "flip": stand * (5 * at_least(angmom, SPIN_SPEED, SPIN_SPEED) + 1) / 6,
        }
