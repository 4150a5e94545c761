"""The domains' facts that registration and the CLI need, in a module that imports nothing
heavy: `import srcp_gym` registers the ids from here without loading dm_control. The domain
classes (`srcp_gym.domains`) read their name, tasks and timing from this table."""

from __future__ import annotations

from typing import NamedTuple


class DomainSpec(NamedTuple):
    tasks: tuple[str, ...]  # the first is the default task
    time_limit: float  # seconds per episode
    control_timestep: float  # seconds per env step

    @property
    def steps_per_episode(self) -> int:
        return round(self.time_limit / self.control_timestep)


_CORNERS = ("reach_top_left", "reach_top_right", "reach_bottom_left", "reach_bottom_right")

SPECS: dict[str, DomainSpec] = {
    "walker": DomainSpec(("stand", "walk", "run", "flip"), 25.0, 0.025),
    "quadruped": DomainSpec(("stand", "walk", "run", "jump"), 20.0, 0.02),
    "cheetah": DomainSpec(("walk", "walk_backward", "run", "run_backward"), 10.0, 0.01),
    # 0.04 s: dm_control.manipulation.shared.constants.CONTROL_TIMESTEP (a test checks it).
    "jaco": DomainSpec(_CORNERS, 10.0, 0.04),
    "point_mass_maze": DomainSpec(_CORNERS, 20.0, 0.02),
}
