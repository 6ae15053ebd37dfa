"""``sf``: the robot driven by the social force model towards its goal (Helbing & Molnar 1995).

The robot is one agent under :func:`~lrmpc.sim.humans.social_force_accelerations`, attracted to its
goal and repelled by the sensed humans and the static obstacles; the new velocity is the current
one plus ``dt`` times the force, clipped to ``v_max``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lrmpc.planning.base import Action, ConfiguredPlanner
from lrmpc.sim.geometry import clip_speed
from lrmpc.sim.humans import SocialForceConfig, social_force_accelerations
from lrmpc.sim.types import Observation


@dataclass(frozen=True)
class SocialForcePlannerConfig:
    """The robot's social force: the humans' default parameters unless overridden."""

    forces: SocialForceConfig = field(default_factory=SocialForceConfig)


class SocialForcePlanner(ConfiguredPlanner):
    """Reactive social-force robot baseline (``sf``)."""

    Config = SocialForcePlannerConfig
    name = "sf"

    def act(self, obs: Observation, *, explain: bool = False) -> Action:
        r, h = obs.robot, obs.humans
        acc = social_force_accelerations(
            r.position[None], r.velocity[None], np.array([r.radius]), r.goal[None], np.array([r.v_max]),
            self.config.forces, mutual=False,
            others_pos=h.positions, others_vel=h.velocities, others_radii=h.radii,
            obstacle_centers=obs.obstacles.centers, obstacle_radii=obs.obstacles.radii,
        )[0]
        v = clip_speed(r.velocity + obs.dt * acc, r.v_max)
        return Action(v, explanation={"force": acc} if explain else {})
