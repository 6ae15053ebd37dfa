"""The numpy reference of the risk features (:mod:`lrmpc.learning.features`): the readable,
array-at-a-time form of the compiled :func:`~lrmpc.learning.features.candidate_features`, column
for column (schema version 4). Tests compare the two; this module is not part of the package."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lrmpc.learning._features_kernel import CAND, HUMAN_FIELDS, OBST
from lrmpc.learning.features import DEFAULT_K_HUMANS, FLOW_SAMPLES
from lrmpc.sim.types import Observation

_N_STATIC_HUMAN = 6  # px .. mask: candidate-independent
_N_STATIC_OBST = 5


def _unit(v: np.ndarray) -> np.ndarray | None:
    n = float(np.hypot(v[0], v[1]))
    return v / n if n > 1e-9 else None


def guide_frame(obs: Observation, guide) -> np.ndarray:
    """Rotation ``R`` (2, 2) with rows = the guide frame's x and y axes in world coordinates."""
    pos = np.asarray(obs.robot.position, float)
    x = _unit(np.asarray(guide, float) - pos)
    if x is None:
        x = _unit(np.asarray(obs.robot.goal, float) - pos)
    if x is None:
        x = np.array([1.0, 0.0])
    return np.array([[x[0], x[1]], [-x[1], x[0]]])


@dataclass
class _Scene:
    """The candidate-independent part of one observation, in the guide frame."""

    R: np.ndarray  # (2, 2) world -> guide frame
    head: np.ndarray  # (6,)
    guide: np.ndarray  # (2,) guide waypoint
    humans: np.ndarray  # (K, 6) px .. mask of the K nearest
    near: np.ndarray  # (n,) indices in all_pos of those n <= K humans, nearest first
    near_vel: np.ndarray  # (n, 2)
    human_vel: np.ndarray  # (H, 2) every sensed human's velocity (its position: all_pos[:H])
    all_pos: np.ndarray  # (N, 2) every sensed human (first) and obstacle centre
    all_reach: np.ndarray  # (N,) its radius + r_robot
    obst: np.ndarray  # (5,) px .. mask of the nearest obstacle
    obst_index: int | None  # its index in all_pos (None: no obstacle)


def _scene(obs: Observation, guide, k_humans: int, view: float, within: float) -> _Scene:
    """The decision's fixed part: distances capped at ``view`` m, obstacles within ``view`` m, humans
    within ``within`` m."""
    r = obs.robot
    pos = np.asarray(r.position, float)
    R = guide_frame(obs, guide)
    vel = R @ np.asarray(r.velocity, float)
    guide_rel = R @ (np.asarray(guide, float) - pos)
    goal_rel = R @ (np.asarray(r.goal, float) - pos)
    goal_dist = float(np.hypot(*goal_rel))
    goal_dir = goal_rel / goal_dist if goal_dist > 1e-9 else np.array([1.0, 0.0])
    head = np.array([vel[0], vel[1], float(np.hypot(*guide_rel)), min(goal_dist, view), goal_dir[0], goal_dir[1]])

    humans = np.zeros((k_humans, _N_STATIC_HUMAN))
    empty = np.zeros((0, 2))
    near, near_vel, human_vel = np.zeros(0, int), empty, empty
    all_pos, all_reach = [empty], [np.zeros(0)]
    h_pos = np.asarray(obs.humans.positions, float).reshape(-1, 2)
    seen = np.hypot(*(h_pos - pos).T) <= within if len(h_pos) else np.zeros(0, bool)
    n_seen = int(seen.sum())
    if n_seen:
        rel = (h_pos[seen] - pos) @ R.T
        reach = np.asarray(obs.humans.radii, float)[seen] + r.radius
        all_pos.append(rel)
        all_reach.append(reach)
        human_vel = np.asarray(obs.humans.velocities, float)[seen] @ R.T
        if k_humans:
            dist = np.hypot(rel[:, 0], rel[:, 1])
            order = np.argsort(dist, kind="stable")[:k_humans]
            n = len(order)
            near = order
            near_vel = human_vel[order]
            humans[:n, 0:2] = rel[order]
            humans[:n, 2:4] = near_vel
            humans[:n, 4] = dist[order] - reach[order]
            humans[:n, 5] = 1.0

    obst, obst_index = np.zeros(_N_STATIC_OBST), None
    o = obs.obstacles
    if len(o):
        rel = (np.asarray(o.centers, float) - pos) @ R.T
        near_obst = np.hypot(rel[:, 0], rel[:, 1]) - np.asarray(o.radii, float) <= view
        rel, radii = rel[near_obst], np.asarray(o.radii, float)[near_obst]
        if len(rel):
            reach = radii + r.radius
            all_pos.append(rel)
            all_reach.append(reach)
            gap = np.hypot(rel[:, 0], rel[:, 1]) - reach
            i = int(np.argmin(gap))
            obst[:] = [rel[i, 0], rel[i, 1], float(radii[i]), gap[i], 1.0]
            obst_index = n_seen + i
    return _Scene(
        R, head, guide_rel, humans, near, near_vel, human_vel,
        np.concatenate(all_pos), np.concatenate(all_reach), obst, obst_index,
    )  # fmt: skip


def flow_against(moves: np.ndarray, unit: np.ndarray, positions: np.ndarray, velocities: np.ndarray) -> np.ndarray:
    """``cand_flow`` ``(M,)``: for each move ``0 -> moves[m]`` ``(M, 2)`` with direction ``unit`` ``(M, 2)``
    (zero for no move), the mean over :data:`FLOW_SAMPLES` points of ``exp(-cos)`` between the
    direction and the velocity of the human (``positions``, ``velocities`` ``(H, 2)``) nearest to the
    point; ``cos = 0`` for a standing human, so ``exp(-cos) = 1`` (also without humans)."""
    m = len(moves)
    if len(positions) == 0 or m == 0:
        return np.ones(m)
    from lrmpc.risk.heuristic import orientation_risk, segment_samples

    pts = segment_samples(np.zeros(2), moves, FLOW_SAMPLES).reshape(-1, 2)  # (M * S, 2)
    d2 = (positions**2).sum(1)[None, :] - 2.0 * (pts @ positions.T)  # (M * S, H), up to |pts|^2
    nearest = velocities[np.argmin(d2, axis=1)].reshape(m, FLOW_SAMPLES, 2)
    return orientation_risk(nearest, unit) / FLOW_SAMPLES  # the heuristic's sum of exp(-cos), averaged


def segment_gaps(moves: np.ndarray, centers: np.ndarray, reach: np.ndarray, cap: float) -> np.ndarray:
    """Surface gaps ``(M, N)``: for each move ``0 -> moves[m]`` ``(M, 2)`` the closest centre distance
    to ``centers`` ``(N, 2)`` along the segment, minus ``reach`` ``(N,)`` (the two radii), capped at
    ``cap`` m (the view range). The closest point is ``s* moves[m]`` with ``s* = clip(c . m / |m|^2, 0, 1)``
    (what :func:`lrmpc.sim.geometry.swept_min_distance` gives for the offsets ``-c`` and ``m - c``),
    computed from the ``(M, N)`` dot products instead of ``(M, N, 2)`` offsets."""
    dot = moves @ centers.T  # (M, N)
    mm = np.einsum("mi,mi->m", moves, moves)[:, None]
    cc = np.einsum("ni,ni->n", centers, centers)[None, :]
    s = np.clip(np.where(mm > 1e-18, dot / np.maximum(mm, 1e-18), 0.0), 0.0, 1.0)
    d = np.sqrt(np.maximum(cc - s * (2.0 * dot - s * mm), 0.0))
    return np.minimum(d - reach[None, :], cap)


def reference_features(
    obs: Observation, candidates, guide, k_humans: int = DEFAULT_K_HUMANS, view_range: float | None = None
) -> np.ndarray:
    """Features ``(M, D)`` float32 of ``candidates`` ``(M, 2)`` (world frame) for one observation.

    ``guide`` ``(2,)`` is the guide waypoint (world frame). ``view_range`` m: the range ``R`` that
    bounds every distance and within which obstacles count (None: the observation's sensing range);
    humans count within ``min(R, obs.sensing_range)``. Columns as :data:`FEATURE_SCHEMA` (see the module docstring);
    ``D = 20 + 8 * k_humans``.
    """
    cands = np.asarray(candidates, float).reshape(-1, 2)
    view = float(obs.sensing_range if view_range is None else view_range)
    sc = _scene(obs, guide, k_humans, view, min(view, obs.sensing_range))
    rel = (cands - np.asarray(obs.robot.position, float)) @ sc.R.T  # (M, 2)
    m = len(cands)
    dist = np.hypot(rel[:, 0], rel[:, 1])
    moving = dist > 1e-9
    safe = np.where(moving, dist, 1.0)
    unit = np.where(moving[:, None], rel / safe[:, None], 0.0)
    cos = np.where(moving, unit[:, 0], 1.0)
    sin = np.where(moving, unit[:, 1], 0.0)
    guide_dist = np.hypot(*(sc.guide[None, :] - rel).T)
    gaps = segment_gaps(rel, sc.all_pos, sc.all_reach, view)  # (M, N): every sensed human and obstacle, once
    min_gap = gaps.min(axis=1) if gaps.shape[1] else np.full(m, view)
    n_h = len(sc.human_vel)
    flow = flow_against(rel, unit, sc.all_pos[:n_h], sc.human_vel)
    cand = np.column_stack([rel[:, 0], rel[:, 1], dist, cos, sin, guide_dist, min_gap, flow])

    humans = np.zeros((m, k_humans, len(HUMAN_FIELDS)))
    humans[:, :, :_N_STATIC_HUMAN] = sc.humans
    humans[:, :, _N_STATIC_HUMAN] = view
    n = len(sc.near)
    if n:
        humans[:, :n, _N_STATIC_HUMAN] = gaps[:, sc.near]
        speed = np.hypot(sc.near_vel[:, 0], sc.near_vel[:, 1])
        vdir = np.where(speed[:, None] > 1e-6, sc.near_vel / np.maximum(speed, 1e-6)[:, None], 0.0)
        humans[:, :n, _N_STATIC_HUMAN + 1] = unit @ vdir.T

    obst = np.zeros((m, len(OBST)))
    obst[:, :_N_STATIC_OBST] = sc.obst
    obst[:, _N_STATIC_OBST] = view
    if sc.obst_index is not None:
        obst[:, _N_STATIC_OBST] = gaps[:, sc.obst_index]

    out = np.empty((m, len(sc.head) + len(CAND) + k_humans * len(HUMAN_FIELDS) + len(OBST)), dtype=np.float32)
    out[:, : len(sc.head)] = sc.head
    c = len(sc.head)
    out[:, c : c + len(CAND)] = cand
    c += len(CAND)
    width = k_humans * len(HUMAN_FIELDS)
    out[:, c : c + width] = humans.reshape(m, width)
    out[:, c + width :] = obst
    return out


def reference_cv_columns(
    obs: Observation,
    candidates,
    k_humans: int = DEFAULT_K_HUMANS,
    view_range: float | None = None,
    samples=6001,
    horizon: float | None = None,
) -> np.ndarray:
    """Schema version 5's columns ``(M, 2 + K)`` (``cand_cv_gap``, ``cand_cv_time``, ``human{k}_cv_gap``)
    by brute force in the world frame: both motions sampled at ``samples`` instants of
    ``[0, horizon]``, the robot at ``v_max`` to the candidate then standing, every sensed human
    within the view range at its velocity; the k-th nearest by centre distance (stable order).
    ``horizon`` s: None is the schema's ``CV_HORIZON_S``."""
    from lrmpc.learning.features import CV_HORIZON_S

    horizon = CV_HORIZON_S if horizon is None else float(horizon)
    cands = np.asarray(candidates, float).reshape(-1, 2)
    view = float(obs.sensing_range if view_range is None else view_range)
    p, r = np.asarray(obs.robot.position, float), obs.robot
    t = np.linspace(0.0, horizon, samples)
    hp, hv, hr = obs.humans.positions, obs.humans.velocities, obs.humans.radii
    d0 = np.linalg.norm(hp - p, axis=1)
    seen = np.flatnonzero(d0 <= min(view, obs.sensing_range))
    near = seen[np.argsort(d0[seen], kind="stable")][:k_humans]
    out = np.full((len(cands), 2 + k_humans), view)
    out[:, 1] = 1.0
    for m, c in enumerate(cands):
        move = c - p
        length = np.linalg.norm(move)
        unit = move / length if length > 1e-9 else np.zeros(2)
        robot = p + np.minimum(t * r.v_max, length)[:, None] * unit  # (T, 2)
        gaps = {}
        for i in seen:
            centre = np.linalg.norm(hp[i] + t[:, None] * hv[i] - robot, axis=1)
            j = int(np.argmin(centre))
            gaps[i] = (min(centre[j] - hr[i] - r.radius, view), t[j] / horizon)
        if gaps:
            best = min(gaps.values(), key=lambda g: g[0])
            if best[0] < view:
                out[m, :2] = best
        for k, i in enumerate(near):
            out[m, 2 + k] = gaps[i][0]
    return out
