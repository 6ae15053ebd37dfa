"""Heuristic waypoint risk of HR-MPC (paper Sec. III.A), vectorised over candidates.

For candidate waypoints ``p_i`` ``(C, 2)`` and ``S`` points sampled uniformly on each segment
robot -> ``p_i`` (the robot's position excluded, ``p_i`` included)::

    gamma_i     = gamma_p + gamma_ori + gamma_g + gamma_dir
    gamma_p     = max_s lambda_dist / (d_min(q_s) + eps)              path risk
    gamma_ori   = lambda_ori * sum_s exp(-cos theta_rth(q_s))          orientation risk
    gamma_g     = lambda_goal * ||p_g - p_i||                           goal distance
    gamma_dir   = lambda_dir * (1 - cos theta_dir)                      goal direction

``d_min(q)``: clearance of the robot disc at ``q`` to the nearest human or obstacle disc (centre
distance minus both radii). ``theta_rth(q)``: angle between the robot's motion direction
(robot -> ``p_i``) and the velocity direction of the human nearest to ``q`` (``cos = 0`` for a
standing human, no term without humans). ``theta_dir``: angle between robot -> ``p_i`` and robot ->
``p_g``. A candidate with any sampled point in collision (``d_min <= 0``) gets ``collision_risk``
as its total risk. The paper has no weights on ``gamma_ori`` and ``gamma_g``: ``lambda_ori`` and
``lambda_goal`` exist for tuning (1 is the paper's form; ``lambda_ori`` is tuned to 0.3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lrmpc.checks import integer_at_least, non_negative, positive


@dataclass(frozen=True)
class HeuristicRiskConfig:
    """Weights of the heuristic risk (see module docstring); distances in m.

    ``lambda_ori`` weights the orientation sum (8 samples x ``exp(-cos)`` in [0.37, 2.72], i.e.
    3-22) against the goal terms (at most about 10 + 4); how the values were chosen:
    ``docs/studies/tuning.md``.
    """

    lambda_dist: float = 1.0
    eps: float = 0.05
    lambda_ori: float = 0.3
    lambda_goal: float = 1.0
    lambda_dir: float = 2.0
    n_samples: int = 8
    collision_risk: float = 1e3

    def __post_init__(self):
        positive(self, "eps", "collision_risk")
        non_negative(self, "lambda_dist", "lambda_ori", "lambda_goal", "lambda_dir")
        integer_at_least(self, 1, "n_samples")


@dataclass
class RiskTerms:
    """Per-candidate terms ``(C,)`` and the total; ``collision`` ``(C,)`` bool."""

    path: np.ndarray
    orientation: np.ndarray
    goal: np.ndarray
    direction: np.ndarray
    collision: np.ndarray
    total: np.ndarray


def segment_samples(start, candidates: np.ndarray, n: int) -> np.ndarray:
    """``n`` points ``(C, n, 2)`` evenly spaced on each segment ``start -> candidate`` (end included)."""
    s = np.arange(1, n + 1) / n
    start = np.asarray(start, float)
    return start + s[None, :, None] * (np.asarray(candidates, float)[:, None, :] - start)


def _center_distances(points, centers):
    """Centre distances ``(C, S, K)`` from ``points`` ``(C, S, 2)`` to ``centers`` ``(K, 2)``."""
    pts = points.reshape(-1, 2)
    sq = (pts**2).sum(axis=1)[:, None] + (centers**2).sum(axis=1)[None, :] - 2.0 * (pts @ centers.T)
    return np.sqrt(np.maximum(sq, 0.0)).reshape(*points.shape[:2], len(centers))


def path_risk(clearance, lambda_dist, eps):
    """``gamma_p`` ``(C,)`` and ``collision`` ``(C,)`` from the clearance ``(C, S)`` of each sampled point."""
    collision = np.any(clearance <= 0.0, axis=1)
    risk = np.where(np.isfinite(clearance), lambda_dist / (np.maximum(clearance, 0.0) + eps), 0.0).max(axis=1)
    return risk, collision


def orientation_risk(nearest_velocity, motion_dir):
    """``sum_s exp(-cos theta_rth)`` ``(C,)`` from the velocity ``(C, S, 2)`` of the human nearest to each
    sampled point and the robot's motion direction ``(C, 2)`` (unit vectors)."""
    speed = np.linalg.norm(nearest_velocity, axis=-1)
    cos = np.einsum("csi,ci->cs", nearest_velocity, motion_dir) / np.maximum(speed, 1e-9)
    cos = np.where(speed > 1e-6, cos, 0.0)
    return np.exp(-cos).sum(axis=1)


def _unit(v):
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 1e-9, v / np.maximum(n, 1e-9), 0.0)


def _combine(cfg, clearance, g_ori, p0, cand, pg, motion) -> RiskTerms:
    """The terms and total from the clearance ``(C, S)``, the orientation risk ``(C,)`` and the geometry."""
    g_p, collision = path_risk(clearance, cfg.lambda_dist, cfg.eps)
    g_g = cfg.lambda_goal * np.linalg.norm(pg - cand, axis=1)
    to_goal = _unit(pg - p0)
    cos_dir = np.where(np.linalg.norm(motion, axis=1) > 0, motion @ to_goal, 1.0)
    g_dir = cfg.lambda_dir * (1.0 - cos_dir)
    total = np.where(collision, cfg.collision_risk, g_p + g_ori + g_g + g_dir)
    return RiskTerms(g_p, g_ori, g_g, g_dir, collision, total)


def heuristic_risk(
    config: HeuristicRiskConfig, robot_position, robot_radius, candidates, guide_point, humans=None, obstacles=None
) -> RiskTerms:
    """Risk of each candidate ``(C, 2)`` given the guide/goal point ``p_g`` (2,), sensed ``humans``
    (:class:`~lrmpc.sim.types.HumanArrays`) and static ``obstacles``."""
    cfg = config
    p0 = np.asarray(robot_position, float)
    cand = np.asarray(candidates, float).reshape(-1, 2)
    pg = np.asarray(guide_point, float)
    empty2, empty1 = np.zeros((0, 2)), np.zeros(0)
    h_pos = humans.positions if humans is not None and len(humans) else empty2
    h_vel = humans.velocities if humans is not None and len(humans) else empty2
    h_rad = humans.radii if humans is not None and len(humans) else empty1
    o_cen = obstacles.centers if obstacles is not None and len(obstacles) else empty2
    o_rad = obstacles.radii if obstacles is not None and len(obstacles) else empty1
    samples = segment_samples(p0, cand, cfg.n_samples)
    motion = _unit(cand - p0)
    clearance = np.full(samples.shape[:2], np.inf)
    g_ori = np.zeros(len(cand))
    if len(h_pos):
        d_h = _center_distances(samples, h_pos)  # (C, S, K)
        clearance = np.minimum(clearance, (d_h - h_rad - robot_radius).min(axis=2))
        g_ori = cfg.lambda_ori * orientation_risk(h_vel[np.argmin(d_h, axis=2)], motion)
    if len(o_cen):
        clearance = np.minimum(clearance, (_center_distances(samples, o_cen) - o_rad - robot_radius).min(axis=2))
    return _combine(cfg, clearance, g_ori, p0, cand, pg, motion)


def arrival_steps(robot_position, samples: np.ndarray, speed: float, dt: float) -> np.ndarray:
    """Step index ``(C, S)`` int at which a robot leaving ``robot_position`` at ``speed`` m/s in a straight
    line reaches each sampled point ``samples`` ``(C, S, 2)``: ``round(||q_s - p_0|| / (speed * dt))``."""
    dist = np.linalg.norm(np.asarray(samples, float) - np.asarray(robot_position, float), axis=-1)
    return np.rint(dist / (speed * dt)).astype(np.int64)


def space_time_risk(
    config: HeuristicRiskConfig,
    robot_position,
    robot_radius,
    candidates,
    guide_point,
    human_positions,
    human_velocities,
    human_radii,
    obstacles=None,
) -> RiskTerms:
    """The heuristic risk of each candidate ``(C, 2)`` against humans that *move*: ``human_positions`` /
    ``human_velocities`` ``(C, S, M, 2)`` are where the ``M`` humans are (and how they move) when the robot
    reaches sampled point ``s`` of candidate ``c`` (``S = config.n_samples``, the points of
    :func:`segment_samples`), ``human_radii`` ``(M,)``. The terms are those of :func:`heuristic_risk`
    with ``d_min(q_s)`` and ``theta_rth(q_s)`` taken at that time; with every human held where it is
    now, the two functions agree. Used for the ``hindsight`` risk labels (:mod:`lrmpc.pipelines.collect`),
    where the times are the recorded future of the episode."""
    cfg = config
    p0 = np.asarray(robot_position, float)
    cand = np.asarray(candidates, float).reshape(-1, 2)
    pg = np.asarray(guide_point, float)
    samples = segment_samples(p0, cand, cfg.n_samples)
    motion = _unit(cand - p0)
    clearance = np.full(samples.shape[:2], np.inf)
    g_ori = np.zeros(len(cand))
    hp = np.asarray(human_positions, float)
    if hp.size:
        hv = np.asarray(human_velocities, float)
        d_h = np.linalg.norm(samples[:, :, None, :] - hp, axis=-1)  # (C, S, M)
        clearance = np.minimum(clearance, (d_h - np.asarray(human_radii, float) - robot_radius).min(axis=2))
        nearest = np.take_along_axis(hv, np.argmin(d_h, axis=2)[:, :, None, None], axis=2)[:, :, 0]
        g_ori = cfg.lambda_ori * orientation_risk(nearest, motion)
    if obstacles is not None and len(obstacles):
        d_o = _center_distances(samples, obstacles.centers) - obstacles.radii - robot_radius
        clearance = np.minimum(clearance, d_o.min(axis=2))
    return _combine(cfg, clearance, g_ori, p0, cand, pg, motion)
