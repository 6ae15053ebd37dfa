"""ORCA humans through the real RVO2 library (``pyrvo``): one RVO2 simulator for the whole crowd.

pyrvo is imported lazily here so that the simulator with social-force humans does not need it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lrmpc.checks import integer_at_least, non_negative, positive
from lrmpc.sim.geometry import circle_polygon


@dataclass(frozen=True)
class OrcaCrowdConfig:
    """RVO2 agent parameters for ORCA humans (m, s). ``pref_noise``: std (m/s) of the tiny noise
    added to preferred velocities to break symmetric deadlocks. ``time_horizon`` 2 s (a symmetric
    crowd jams with 5 s). ``robot_margin``: aware humans see the robot's radius enlarged by this
    much; ORCA expects every agent to take half of the avoidance, and a robot that does not
    reciprocate (e.g. stands still) would otherwise be grazed into by humans. ``radius_margin`` m:
    added to each human's radius inside RVO2 only (its body keeps ``crowd.radius``; CrowdNav's
    ORCA adds 0.01). ``arrival_time`` s: a human heads for its goal at ``min(v_pref, d / arrival_time)``
    (``d`` its distance to the goal; None: the step ``dt``, arriving in one step; CrowdNav: 1 s,
    a unit vector shortened to ``d`` inside 1 m)."""

    neighbor_dist: float = 5.0
    max_neighbors: int = 10
    time_horizon: float = 2.0
    time_horizon_obst: float = 1.0
    pref_noise: float = 0.01
    robot_margin: float = 0.15
    radius_margin: float = 0.0
    arrival_time: float | None = None

    def __post_init__(self):
        positive(self, "neighbor_dist", "time_horizon", "time_horizon_obst")
        non_negative(self, "pref_noise", "robot_margin")
        integer_at_least(self, 1, "max_neighbors")


def require_pyrvo():
    """Import ``pyrvo`` or raise an error that says how to install it."""
    try:
        import pyrvo
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError("ORCA needs the RVO2 bindings: pip install pyrvo") from exc
    return pyrvo


def add_circle_obstacles(sim, centers: np.ndarray, radii: np.ndarray, inflate: float = 0.0) -> None:
    """Add circles to an RVO2 simulator as counter-clockwise polygons and process them."""
    for c, r in zip(centers, radii):
        sim.add_obstacle([(float(x), float(y)) for x, y in circle_polygon(c, float(r) + inflate)])
    if len(radii):
        sim.process_obstacles()


class OrcaCrowd:
    """Moves ``N`` humans with ORCA. The robot, when given, is one more RVO2 agent whose state is
    overwritten every step with the real robot's (aware humans); otherwise humans ignore it."""

    def __init__(
        self,
        cfg: OrcaCrowdConfig,
        dt: float,
        radii: np.ndarray,
        v_max: float,
        positions: np.ndarray,
        obstacle_centers: np.ndarray,
        obstacle_radii: np.ndarray,
        robot_radius: float | None,
    ):
        pyrvo = require_pyrvo()
        self.cfg = cfg
        self.sim = pyrvo.RVOSimulator(
            dt,
            cfg.neighbor_dist,
            cfg.max_neighbors,
            cfg.time_horizon,
            cfg.time_horizon_obst,
            (float(radii[0]) if len(radii) else 0.3) + cfg.radius_margin,
            v_max,
        )
        add_circle_obstacles(self.sim, obstacle_centers, obstacle_radii)
        for p, r in zip(positions, radii):
            i = self.sim.add_agent((float(p[0]), float(p[1])))
            self.sim.set_agent_radius(i, float(r) + cfg.radius_margin)
            self.sim.set_agent_max_speed(i, v_max)
        self.n = len(positions)
        self.robot_index = None
        if robot_radius is not None:
            self.robot_index = self.sim.add_agent((0.0, 0.0))
            self.sim.set_agent_radius(self.robot_index, float(robot_radius) + cfg.robot_margin)

    def step(
        self,
        positions: np.ndarray,
        velocities: np.ndarray,
        pref_velocities: np.ndarray,
        rng: np.random.Generator,
        robot_position=None,
        robot_velocity=None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Advance one step from the given human state ``(N, 2)`` (the simulator's arrays are the
        source of truth); returns new human positions and velocities ``(N, 2)``."""
        pref = pref_velocities + rng.normal(0.0, self.cfg.pref_noise, pref_velocities.shape)
        for i in range(self.n):
            self.sim.set_agent_position(i, (float(positions[i, 0]), float(positions[i, 1])))
            self.sim.set_agent_velocity(i, (float(velocities[i, 0]), float(velocities[i, 1])))
            self.sim.set_agent_pref_velocity(i, (float(pref[i, 0]), float(pref[i, 1])))
        if self.robot_index is not None:
            k = self.robot_index
            self.sim.set_agent_position(k, (float(robot_position[0]), float(robot_position[1])))
            self.sim.set_agent_velocity(k, (float(robot_velocity[0]), float(robot_velocity[1])))
            self.sim.set_agent_pref_velocity(k, (float(robot_velocity[0]), float(robot_velocity[1])))
        self.sim.do_step()
        pos = np.empty((self.n, 2))
        vel = np.empty((self.n, 2))
        for i in range(self.n):
            p, v = self.sim.get_agent_position(i), self.sim.get_agent_velocity(i)
            pos[i] = (p.x, p.y)
            vel[i] = (v.x, v.y)
        return pos, vel
