"""``orca``: the robot as an RVO2 agent (real RVO2 through ``pyrvo``; van den Berg et al. 2011).

Each decision builds the RVO2 agents from the observation: the robot with a preferred velocity
towards its goal, each sensed human at its observed position and velocity (preferred velocity =
observed velocity), and the static circles as counter-clockwise polygons (added once). One RVO2
step gives the robot's collision-free velocity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lrmpc.checks import integer_at_least, non_negative, positive
from lrmpc.planning.base import Action, ConfiguredPlanner
from lrmpc.sim.humans.orca_crowd import add_circle_obstacles, require_pyrvo
from lrmpc.sim.types import Observation


@dataclass(frozen=True)
class OrcaPlannerConfig:
    """RVO2 parameters of the robot agent (m, s). ``neighbor_dist``: how far other agents are
    considered (None: the observation's sensing range). ``safety_margin`` inflates the robot radius.
    ``pref_noise``: std (m/s) of a tiny perturbation of the preferred velocity that breaks
    symmetric deadlocks (seeded by :meth:`reset`)."""

    neighbor_dist: float | None = None
    max_neighbors: int = 10
    time_horizon: float = 2.0
    time_horizon_obst: float = 1.0
    safety_margin: float = 0.05
    pref_noise: float = 0.01

    def __post_init__(self):
        positive(self, "neighbor_dist", optional=True)
        positive(self, "time_horizon", "time_horizon_obst")
        non_negative(self, "safety_margin", "pref_noise")
        integer_at_least(self, 1, "max_neighbors")


class OrcaPlanner(ConfiguredPlanner):
    """Reactive ORCA robot baseline (``orca``)."""

    Config = OrcaPlannerConfig
    name = "orca"

    def __init__(self, config=None):
        super().__init__(config)
        self._pyrvo = require_pyrvo()
        self._rng = np.random.default_rng(0)

    def reset(self, *, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(seed)

    def _simulator(self, obs: Observation):
        # A fresh RVO2 simulator per decision: RVO2's clearAgents() leaves dangling agent
        # pointers in its k-d tree (undefined behaviour, seen as NaN velocities), so it is never reused.
        c = self.config
        sim = self._pyrvo.RVOSimulator(
            obs.dt,
            obs.sensing_range if c.neighbor_dist is None else c.neighbor_dist,
            c.max_neighbors,
            c.time_horizon,
            c.time_horizon_obst,
            obs.robot.radius,
            obs.robot.v_max,
        )
        add_circle_obstacles(sim, obs.obstacles.centers, obs.obstacles.radii)
        return sim

    def act(self, obs: Observation, *, explain: bool = False) -> Action:
        sim = self._simulator(obs)
        r = obs.robot
        to_goal = r.goal - r.position
        dist = float(np.linalg.norm(to_goal))
        pref = to_goal / max(dist, 1e-9) * min(r.v_max, dist / obs.dt)
        pref = pref + self._rng.normal(0.0, self.config.pref_noise, 2)
        k = sim.add_agent((float(r.position[0]), float(r.position[1])))
        sim.set_agent_radius(k, r.radius + self.config.safety_margin)
        sim.set_agent_max_speed(k, r.v_max)
        sim.set_agent_velocity(k, (float(r.velocity[0]), float(r.velocity[1])))
        sim.set_agent_pref_velocity(k, (float(pref[0]), float(pref[1])))
        h = obs.humans
        for p, v, rad in zip(h.positions, h.velocities, h.radii):
            j = sim.add_agent((float(p[0]), float(p[1])))
            sim.set_agent_radius(j, float(rad))
            sim.set_agent_max_speed(j, max(float(np.linalg.norm(v)), 1e-3) * 1.01)
            sim.set_agent_velocity(j, (float(v[0]), float(v[1])))
            sim.set_agent_pref_velocity(j, (float(v[0]), float(v[1])))
        sim.do_step()
        out = sim.get_agent_velocity(k)
        v = np.array([out.x, out.y])
        return Action(v, explanation={"preferred_velocity": pref} if explain else {})
