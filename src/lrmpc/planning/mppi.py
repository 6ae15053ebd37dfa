"""``mppi``: sampling-based MPC in the style of nav2's MPPI controller (model predictive path
integral control, Williams et al., "Information-Theoretic MPC for Model-Based Reinforcement
Learning", ICRA 2017; nav2's ``mppi_controller`` and its critics).

The robot is the holonomic single integrator ``p_{t+1} = p_t + u_t dt`` with ``dt`` the
observation's control period and ``||u_t|| <= v_max`` (the robot's); the horizon has
``T = round(horizon_s / dt)`` steps. Each decision:

1. the nominal control sequence ``U`` ``(T, 2)`` is the previous decision's shifted by one step (its
   last control repeated); at an episode's start, ``v_max`` towards the guide waypoint at every step;
2. ``K = samples`` sequences ``U_k = clip(U + E_k)`` with ``E_k ~ N(0, noise_std^2)`` per step and
   axis (``E_0 = 0`` when ``include_nominal``), each control clipped to the speed disc; they are
   rolled out to trajectories ``p_{k,0..T}``;
3. the cost ``S_k`` is the sum of the critics below plus nav2's control-cost term
   ``gamma / noise_std^2 sum_t U_t . (U_{k,t} - U_t)``;
4. the importance weights are ``w_k = exp(-(S_k - min_j S_j) / temperature) / sum_j (...)`` and
   the new nominal sequence is ``U = sum_k w_k U_k`` (steps 2-4 run ``iterations`` times);
5. the command is ``U_0``. When every sample collides (``min S >= collision_cost``) the decision
   is a fallback: the lowest-cost sample's first control (an average of colliding motions means
   nothing), and ``Action.fallback`` says so.

Critics (``R`` the robot's radius, ``c`` a clearance in m, ``[x]_+ = max(x, 0)``):

* goal: ``w_goal mean_t ||p_t - g||`` while the goal is within ``goal_activation`` m (None:
  ``v_max T dt``, what the horizon can reach); otherwise
* path follow: ``w_path_follow ||p_T - w||``, ``w`` the point ``follow_ratio v_max T dt`` m along
  the guide's path (beyond what the horizon reaches, so that full speed along it costs least) (the Multi-RRT path of :mod:`lrmpc.planning.global_`, re-planned as the robot moves, or the
  straight line, ``guide``), and path align: ``w_path_align mean_t dist(p_t, path)``;
* static obstacles: per step and circle ``c = ||p_t - o|| - r_o - R``; ``collision_cost`` for
  each ``c < 0``, else ``w_obstacle [obstacle_inflation - c]_+^2 dt``;
* humans, predicted at constant velocity (:func:`~lrmpc.planning.mpc.controller.constant_velocity`):
  per step and human ``c = ||p_t - q_t|| - r_h - R - human_margin``; ``collision_cost`` for each
  ``c < 0``, else ``w_human [human_inflation - c]_+^2 dt``;
* smoothness: ``w_smooth sum_t ||u_t - u_{t-1}||^2`` with ``u_{-1}`` the robot's velocity.

Everything about the world comes from the observation (``dt``, robot radius and speed, the sensed
humans, the obstacles, the known map or the region around robot and goal for the Multi-RRT).
Vectorised numpy: one decision costs ``O(iterations K T (M + O + P))`` for ``M`` humans, ``O``
obstacles and ``P`` path segments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lrmpc.planning.base import Action, ConfiguredPlanner
from lrmpc.planning.global_.base import lookahead_point
from lrmpc.sim.types import Observation

GUIDES = ("multi-rrt", "goal")


@dataclass(frozen=True)
class MPPIConfig:
    """Sampling (``samples`` K, ``horizon_s`` s, ``iterations``, ``noise_std`` m/s, ``temperature``,
    ``gamma``, ``include_nominal``), guidance (``guide``: ``"multi-rrt"`` or ``"goal"``;
    ``guide_clearance`` m between the robot's disc and the obstacles on the Multi-RRT path;
    ``goal_activation`` m or None; ``follow_ratio``) and the critics' weights and distances (m) of the module
    docstring. The values chosen and how: docs/crowdnav.md."""

    samples: int = 500
    horizon_s: float = 3.0
    iterations: int = 1
    noise_std: float = 0.8
    temperature: float = 0.1
    gamma: float = 0.015
    include_nominal: bool = True
    guide: str = "multi-rrt"
    guide_clearance: float = 0.5
    goal_activation: float | None = None
    follow_ratio: float = 2.0
    w_goal: float = 5.0
    w_path_follow: float = 2.0
    w_path_align: float = 0.5
    w_obstacle: float = 10.0
    obstacle_inflation: float = 0.5
    w_human: float = 50.0
    human_inflation: float = 0.5
    human_margin: float = 0.1
    collision_cost: float = 100.0
    w_smooth: float = 0.2

    def __post_init__(self):
        for name in ("samples", "iterations"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"mppi: {name} must be an integer >= 1, got {v!r}")
        for name in ("horizon_s", "noise_std", "temperature", "collision_cost", "follow_ratio"):
            v = getattr(self, name)
            if not (_number(v) and v > 0):
                raise ValueError(f"mppi: {name} must be a positive number, got {v!r}")
        for name in (
            "gamma",
            "guide_clearance",
            "w_goal",
            "w_path_follow",
            "w_path_align",
            "w_obstacle",
            "obstacle_inflation",
            "w_human",
            "human_inflation",
            "human_margin",
            "w_smooth",
        ):
            v = getattr(self, name)
            if not (_number(v) and v >= 0):
                raise ValueError(f"mppi: {name} must be a number >= 0, got {v!r}")
        if self.goal_activation is not None and not (_number(self.goal_activation) and self.goal_activation > 0):
            raise ValueError(
                f"mppi: goal_activation must be a positive number of m or null, got {self.goal_activation!r}"
            )
        if self.guide not in GUIDES:
            raise ValueError(f"mppi: guide must be one of {', '.join(GUIDES)}, got {self.guide!r}")
        if not isinstance(self.include_nominal, bool):
            raise ValueError(f"mppi: include_nominal must be true/false, got {self.include_nominal!r}")


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def importance_weights(costs: np.ndarray, temperature: float) -> np.ndarray:
    """MPPI's weights ``(K,)``: ``exp(-(S_k - min S) / temperature)`` normalised to sum 1."""
    s = np.asarray(costs, float)
    w = np.exp(-(s - s.min()) / temperature)
    return w / w.sum()


def clip_speed(u: np.ndarray, v_max: float) -> np.ndarray:
    """Controls ``(..., 2)`` scaled into the disc ``||u|| <= v_max``."""
    speed = np.linalg.norm(u, axis=-1, keepdims=True)
    return u * np.minimum(1.0, v_max / np.maximum(speed, 1e-12))


def polyline_distance(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Distance (m) of ``points`` ``(..., 2)`` to the polyline ``path`` ``(P, 2)``, shape ``(...)``."""
    path = np.asarray(path, float).reshape(-1, 2)
    if len(path) == 1:
        return np.linalg.norm(points - path[0], axis=-1)
    a, d = path[:-1], np.diff(path, axis=0)  # (S, 2)
    rel = points[..., None, :] - a  # (..., S, 2)
    t = np.clip(np.einsum("...si,si->...s", rel, d) / np.maximum(np.einsum("si,si->s", d, d), 1e-12), 0.0, 1.0)
    gap = rel - t[..., None] * d
    return np.sqrt(np.einsum("...si,...si->...s", gap, gap).min(axis=-1))


class MPPIPlanner(ConfiguredPlanner):
    """nav2-style MPPI over the single integrator (``mppi``, module docstring)."""

    Config = MPPIConfig
    name = "mppi"

    def __init__(self, config=None):
        super().__init__(config)
        from lrmpc.planning.risk_mpc import make_guide

        self.guide = make_guide(self.config.guide, self.config.guide_clearance)
        self.reset()

    def reset(self, *, seed: int | None = None) -> None:
        self.guide.reset(seed)
        self._rng = np.random.default_rng(seed)
        self._nominal: np.ndarray | None = None

    def safe_action(self, obs: Observation) -> Action:
        """The next control of the previous nominal sequence, or braking without one (planner guard)."""
        u = np.zeros(2) if self._nominal is None or len(self._nominal) < 2 else self._nominal[1].copy()
        return Action(
            u, fallback=True, explanation={"safe_action": "shifted" if self._nominal is not None else "brake"}
        )

    # ------------------------------------------------------------------ costs
    def trajectory_costs(
        self, obs: Observation, controls: np.ndarray, path: np.ndarray, predictions: np.ndarray
    ) -> np.ndarray:
        """The critics' cost ``(K,)`` of control sequences ``controls`` ``(K, T, 2)`` from the
        robot's state; ``path`` ``(P, 2)`` the guide path, ``predictions`` ``(M, T + 1, 2)`` the humans."""
        c, r, dt = self.config, obs.robot, obs.dt
        steps = controls.shape[1]
        traj = r.position + np.cumsum(controls, axis=1) * dt  # (K, T, 2): p_1..p_T
        reach = r.v_max * steps * dt
        activation = reach if c.goal_activation is None else c.goal_activation
        if np.linalg.norm(r.goal - r.position) <= activation:
            cost = c.w_goal * np.linalg.norm(traj - r.goal, axis=-1).mean(axis=1)
        else:
            target = lookahead_point(path, r.position, c.follow_ratio * reach)
            cost = c.w_path_follow * np.linalg.norm(traj[:, -1] - target, axis=-1)
            if c.w_path_align > 0:
                cost = cost + c.w_path_align * polyline_distance(traj, path).mean(axis=1)
        o = obs.obstacles
        if len(o):
            clear = np.linalg.norm(traj[:, :, None] - o.centers, axis=-1) - o.radii - r.radius  # (K, T, O)
            cost = cost + self._proximity(clear, c.w_obstacle, c.obstacle_inflation, dt)
        if len(predictions):
            h = obs.humans
            q = predictions[:, 1:].transpose(1, 0, 2)  # (T, M, 2)
            clear = np.linalg.norm(traj[:, :, None] - q, axis=-1) - h.radii - r.radius - c.human_margin
            cost = cost + self._proximity(clear, c.w_human, c.human_inflation, dt)
        du = np.diff(controls, axis=1, prepend=np.broadcast_to(r.velocity, (len(controls), 1, 2)))
        return cost + c.w_smooth * np.einsum("kti,kti->k", du, du)

    def _proximity(self, clear: np.ndarray, weight: float, inflation: float, dt: float) -> np.ndarray:
        """``collision_cost`` per negative clearance, else the inflation penalty; summed to ``(K,)``."""
        hit = clear < 0
        near = np.where(hit, 0.0, np.maximum(inflation - clear, 0.0) ** 2)
        flat = near.reshape(len(near), -1)
        return self.config.collision_cost * hit.reshape(len(hit), -1).sum(axis=1) + weight * dt * flat.sum(axis=1)

    # ------------------------------------------------------------------ decision
    def act(self, obs: Observation, *, explain: bool = False) -> Action:
        from lrmpc.planning.mpc.controller import constant_velocity

        c, r, dt = self.config, obs.robot, obs.dt
        steps = max(1, int(round(c.horizon_s / dt)))
        waypoint, path = self.guide.waypoint(obs, r.v_max * steps * dt)
        path = np.array([r.position, r.goal]) if path is None else np.asarray(path, float)
        nominal = self._initial(obs, steps, waypoint)
        h = obs.humans
        predictions = constant_velocity(h.positions, h.velocities, steps, dt) if len(h) else np.zeros((0, steps + 1, 2))
        for _ in range(c.iterations):
            noise = self._rng.normal(0.0, c.noise_std, (c.samples, steps, 2))
            if c.include_nominal:
                noise[0] = 0.0
            controls = clip_speed(nominal + noise, r.v_max)
            costs = self.trajectory_costs(obs, controls, path, predictions)
            if c.gamma > 0:
                costs = costs + c.gamma / c.noise_std**2 * np.einsum("ti,kti->k", nominal, controls - nominal)
            weights = importance_weights(costs, c.temperature)
            nominal = clip_speed(np.einsum("k,kti->ti", weights, controls), r.v_max)
        best = int(np.argmin(costs))
        fallback = bool(costs[best] >= c.collision_cost)
        if fallback:
            nominal = controls[best]
        self._nominal = nominal
        explanation = {}
        if explain:
            traj = r.position + np.vstack([np.zeros((1, 2)), np.cumsum(nominal, axis=0) * dt])
            ends = r.position + np.cumsum(controls[:64], axis=1)[:, -1] * dt
            explanation = {
                "global_path": path,
                "chosen": np.asarray(waypoint, float),
                "predicted_trajectory": traj,
                "candidates": ends,
                "risk": costs[:64],
            }
        return Action(nominal[0].copy(), fallback=fallback, explanation=explanation)

    def _initial(self, obs: Observation, steps: int, waypoint) -> np.ndarray:
        """The nominal sequence ``(T, 2)``: the previous one shifted by a step, or ``v_max`` towards
        the waypoint at the episode's start (or when the horizon changed with ``dt``)."""
        prev = self._nominal
        if prev is not None and len(prev) == steps:
            return np.vstack([prev[1:], prev[-1:]])
        r = obs.robot
        to = np.asarray(waypoint, float) - r.position
        dist = float(np.linalg.norm(to))
        u = to / max(dist, 1e-9) * min(r.v_max, dist / (steps * obs.dt))
        return np.tile(u, (steps, 1))
