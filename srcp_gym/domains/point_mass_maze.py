"""Point-mass maze: URLB's four-room reaching task, on our own model in assets/."""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path

import numpy as np
from dm_control import mujoco
from dm_control.utils import rewards

from .base import Domain

ASSET = Path(__file__).resolve().parent.parent / "assets" / "point_mass_maze.xml"
TARGETS = {
    "reach_top_left": (-0.15, 0.15, 0.01),
    "reach_top_right": (0.15, 0.15, 0.01),
    "reach_bottom_left": (-0.15, -0.15, 0.01),
    "reach_bottom_right": (0.15, -0.15, 0.01),
}
TARGET_SIZE = 0.015
START_X, START_Y = (-0.29, -0.15), (0.15, 0.29)


def reach_reward(mass_pos: np.ndarray, target: np.ndarray, control: np.ndarray) -> float:
    dist = float(np.linalg.norm(np.asarray(mass_pos) - np.asarray(target)))
    near = rewards.tolerance(dist, bounds=(0, TARGET_SIZE), margin=TARGET_SIZE)
    small_control = rewards.tolerance(control, margin=1, value_at_margin=0, sigmoid="quadratic")
    return float(near * (np.mean(small_control) + 4) / 5)


class PointMassMaze(Domain):
    name = "point_mass_maze"
    tasks = tuple(TARGETS)
    camera_id = 0
    time_limit = 20.0
    control_timestep = 0.02

    def make_physics(self):
        physics = mujoco.Physics.from_xml_path(str(ASSET))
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
        pos = p.named.data.geom_xpos["pointmass"]
        ctrl = p.control()
        return {t: reach_reward(pos, np.asarray(xyz), ctrl) for t, xyz in TARGETS.items()}
