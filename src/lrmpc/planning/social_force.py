"""``sf``: the robot driven by the social force model towards its goal (Helbing & Molnar 1995).

The robot is one agent under :func:`~lrmpc.sim.humans.social_force_accelerations`, attracted to its
goal and repelled by the sensed humans and the static obstacles; the new velocity is the current
one plus ``dt`` times the force, clipped to ``v_max``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lrmpc.checks import non_negative, require
from lrmpc.planning.base import Action, ConfiguredPlanner
from lrmpc.sim.geometry import clip_speed
from lrmpc.sim.humans import SocialForceConfig, social_force_accelerations
from lrmpc.sim.types import Observation


@dataclass(frozen=True)
class SocialForcePlannerConfig:
    """The robot's social force: the humans' default parameters unless overridden.
    ``noise``: std (m/s) of a small seeded velocity perturbation per decision that breaks the
    symmetric deadlocks of a pure force field (e.g. stuck on the line through an obstacle's centre).
    ``velocity_horizon`` (s): humans repel with the velocity-dependent elliptical specification II
    (Johansson et al. 2007) over this horizon, so the robot side-steps a human on a collision course
    (with the circular form, 0, it only backs away from an oncoming human and is run over)."""

    forces: SocialForceConfig = field(default_factory=SocialForceConfig)
    noise: float = 0.02
    velocity_horizon: float = 2.0

    def __post_init__(self):
        if isinstance(self.forces, dict):  # from --set sf.forces.A=... or a config file
            object.__setattr__(self, "forces", SocialForceConfig(**self.forces))
        non_negative(self, "noise", "velocity_horizon")
        require(self, "forces", isinstance(self.forces, SocialForceConfig), "a SocialForceConfig")


class SocialForcePlanner(ConfiguredPlanner):
    """Reactive social-force robot baseline (``sf``)."""

    Config = SocialForcePlannerConfig
    name = "sf"

    def __init__(self, config=None):
        super().__init__(config)
        self._rng = np.random.default_rng(0)

    def reset(self, *, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(seed)

    def act(self, obs: Observation, *, explain: bool = False) -> Action:
        r, h = obs.robot, obs.humans
        acc = social_force_accelerations(
            r.position[None],
            r.velocity[None],
            np.array([r.radius]),
            r.goal[None],
            np.array([r.v_max]),
            self.config.forces,
            mutual=False,
            others_horizon=self.config.velocity_horizon,
            others_pos=h.positions,
            others_vel=h.velocities,
            others_radii=h.radii,
            obstacle_centers=obs.obstacles.centers,
            obstacle_radii=obs.obstacles.radii,
        )[0]
        noise = self._rng.normal(0.0, self.config.noise, 2)
        v = clip_speed(r.velocity + obs.dt * acc + noise, r.v_max)
        return Action(v, explanation={"force": acc} if explain else {})
