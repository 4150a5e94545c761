"""Point-mass maze: URLB's four-room reaching task, on our model in assets/ (URLB's look:
dm_control's suite common skybox, visual settings and materials)."""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path

import numpy as np
from dm_control import mujoco
from dm_control.suite import common
from dm_control.utils import rewards

from ..domain_specs import SPECS
from .base import Domain

ASSET = Path(__file__).resolve().parent.parent / "assets" / "point_mass_maze.xml"
# Keyed by the task names of SPECS (top left, top right, bottom left, bottom right).
TARGETS = dict(zip(SPECS["point_mass_maze"].tasks, [(-0.15, 0.15, 0.01), (0.15, 0.15, 0.01),
                                                    (-0.15, -0.15, 0.01), (0.15, -0.15, 0.01)],
                   strict=True))
TARGET_SIZE = 0.015
START_X, START_Y = (-0.29, -0.15), (0.15, 0.29)


def reach_reward(dist: float, control: np.ndarray) -> float:
    near = rewards.tolerance(dist, bounds=(0, TARGET_SIZE), margin=TARGET_SIZE)
    small_control = rewards.tolerance(control, margin=1, value_at_margin=0, sigmoid="quadratic")
    return float(near * (np.mean(small_control) + 4) / 5)


class PointMassMaze(Domain):
    name = "point_mass_maze"
    tasks, time_limit, control_timestep = SPECS[name]
    camera_id = 0
    goal_radius = TARGET_SIZE

    @classmethod
    def model_source(cls, task: str):
        return ASSET.read_text(), common.ASSETS

    def make_physics(self):
        physics = mujoco.Physics.from_xml_string(*self.model_source(self.task))
        physics.named.model.geom_pos["target"] = TARGETS[self.task]
        return physics

    def initialize_episode(self, random) -> None:
        p = self.physics
        p.named.data.qpos["root_x"] = random.uniform(*START_X)
        p.named.data.qpos["root_y"] = random.uniform(*START_Y)

    def observation_dict(self) -> OrderedDict:
        p = self.physics
        return OrderedDict(position=p.position(), velocity=p.velocity())

    def task_rewards(self, physics=None) -> dict[str, float]:
        p = physics or self.physics
        ctrl = p.control()
        return {t: reach_reward(d, ctrl) for t, d in self.goal_distances(p).items()}

    def goal_distances(self, physics=None) -> dict[str, float]:
        pos = (physics or self.physics).named.data.geom_xpos["pointmass"]
        return {t: float(np.linalg.norm(pos - np.asarray(xyz))) for t, xyz in TARGETS.items()}

    def goal_state(self, task: str) -> np.ndarray:
        """The mass at rest on ``task``'s target; the current state is left as it was."""
        if task not in TARGETS:
            raise ValueError(f"Unknown task {task!r} for {self.name}; valid: {list(TARGETS)}.")
        saved, p = self.get_state(), self.physics
        with p.reset_context():
            p.named.data.qpos["root_x"], p.named.data.qpos["root_y"] = TARGETS[task][:2]
            p.data.qvel[:] = 0.0
        goal = self.get_state()
        self.set_state(saved)
        return goal
