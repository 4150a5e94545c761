"""Cheetah: URLB's walk / run in both directions, on a ground plane twice the suite's length."""

from __future__ import annotations

from collections import OrderedDict

from dm_control.suite import cheetah as suite_cheetah
from lxml import etree

from ..domain_specs import SPECS
from .base import Domain, at_least, quiet_absl

WALK_SPEED, RUN_SPEED = 2.0, 10.0
GROUND_SIZE = 200


class Cheetah(Domain):
    name = "cheetah"
    tasks, time_limit, control_timestep = SPECS[name]
    camera_id = 0

    @classmethod
    def model_source(cls, task: str):
        xml, assets = suite_cheetah.get_model_and_assets()
        root = etree.fromstring(xml)
        ground = root.find(".//geom[@name='ground']")
        sizes = ground.attrib["size"].split()
        ground.attrib["size"] = " ".join([str(GROUND_SIZE), *sizes[1:]])
        return etree.tostring(root), assets

    def make_physics(self):
        with quiet_absl():  # the suite model uses a deprecated compiler attribute
            return suite_cheetah.Physics.from_xml_string(*self.model_source(self.task))

    def initialize_episode(self, random) -> None:
        p = self.physics
        limited = p.model.jnt_limited == 1
        lower, upper = p.model.jnt_range[limited].T
        p.data.qpos[limited] = random.uniform(lower, upper)
        # The suite lets the model settle before the episode starts.
        p.step(nstep=200)
        p.data.time = 0

    def observation_dict(self) -> OrderedDict:
        p = self.physics
        return OrderedDict(position=p.data.qpos[1:].copy(), velocity=p.velocity())

    def task_rewards(self, physics=None) -> dict[str, float]:
        v = (physics or self.physics).speed()
        return {
            "walk": at_least(v, WALK_SPEED, WALK_SPEED),
            "walk_backward": at_least(-v, WALK_SPEED, WALK_SPEED),
            "run": at_least(v, RUN_SPEED, RUN_SPEED),
            "run_backward": at_least(-v, RUN_SPEED, RUN_SPEED),
        }
