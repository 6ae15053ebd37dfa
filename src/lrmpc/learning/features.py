"""The PENN input: one versioned feature vector per (observation, candidate waypoint, guide waypoint).

Frame. Every vector is expressed in the *guide frame*: origin at the robot, x-axis pointing from the
robot to the guide waypoint (to the goal when the guide waypoint coincides with the robot, to the
world x-axis when that coincides too). Risk does not depend on the world's orientation, so this
makes the features rotation invariant and the data go further; no world heading is stored.
Angles appear as ``(cos, sin)`` pairs, never raw (no wrap-around at +-pi).

Scale. Every distance is bounded by the *view range* ``R`` (m): the sensing range of the observation,
or the range the model was trained with when that is shorter (:func:`candidate_features`'s
``view_range``). Humans and obstacles farther than ``R`` are not in the features, gaps are capped at
``R`` and the goal is a bearing plus a distance capped at ``R``; so the features of any arena, of
any size or shape, lie in the range of the training data.

Schema version 4 (``K = k_humans``, 8 by default, ``D = 20 + 8 K`` = 84):

==========================  ====  ==========================================================
name                        dims  meaning (metres, m/s, guide frame)
==========================  ====  ==========================================================
robot_vx, robot_vy             2  robot velocity
guide_dist                     1  distance robot -> guide waypoint (the guide lies at (d, 0))
goal_dist, goal_cos, goal_sin  3  goal: distance (capped at ``R``) and bearing
cand_dx, cand_dy               2  candidate relative to the robot
cand_dist, cand_cos, cand_sin  3  candidate: distance and bearing (cos = alignment with guide)
cand_guide_dist                1  distance candidate -> guide waypoint
cand_min_gap                   1  clearance of the straight move robot -> candidate: the smallest
                                  surface gap between the robot disc anywhere on that segment and
                                  any sensed human (current position) or obstacle, capped at
                                  ``R``
cand_flow                      1  how much the move goes against the crowd's flow: the mean over
                                  ``FLOW_SAMPLES`` points evenly spaced on the segment (end
                                  included) of ``exp(-cos)``, the cosine between the move's
                                  direction and the velocity of the sensed human nearest to that
                                  point (0 for a standing human; 1 with no human or no move)
human{k}_px, _py               2  k-th nearest sensed human (by centre distance), relative position
human{k}_vx, _vy               2  its velocity (absolute, in the guide frame)
human{k}_gap                   1  surface gap ``|p_h - p_r| - r_h - r_robot`` (negative = overlap)
human{k}_mask                  1  1 for a real human, 0 for padding
human{k}_seg_gap               1  surface gap between the robot disc on the segment robot ->
                                  candidate and this human, capped at ``R``
human{k}_seg_cos               1  cosine between this human's velocity and the move's direction
                                  (0 for a standing human or a zero move)
obst_px, obst_py               2  centre of the nearest static obstacle (by surface gap), when
                                  its surface lies within ``R`` of the robot's centre
obst_radius                    1  its radius
obst_gap                       1  surface gap ``|c - p_r| - r_c - r_robot``
obst_mask                      1  1 when there is an obstacle, 0 otherwise
obst_seg_gap                   1  segment gap to that obstacle, capped at ``R``
==========================  ====  ==========================================================

Padding: a missing human's or obstacle's columns are all 0 except its ``seg_gap``, which is
``R`` ("nothing near the move"), as is ``cand_min_gap`` with nothing sensed.

Why version 2 added the candidate-dependent geometry (``cand_guide_dist``, the segment gaps and
cosines): with version 1 the PENN had to learn "does the segment to this candidate pass a human"
and ``||p_g - p_i||`` from raw coordinates. On 40k samples it did not: its mean risk ranked the
1 m ring lowest in nearly every decision (chosen distance 1.0 m vs 3.4-3.7 m for the heuristic),
so LR-MPC crept to the goal in short hops (mean 88 s per episode against HR-MPC's 32 s). The added
columns are plain geometry of the observation and the candidate, the same quantities any risk of a
move depends on (the heuristic's path and goal terms, and the rollout labels' closest approach).

The ``cand_*`` columns and the humans' and obstacle's ``seg_*`` columns differ between the
candidates of one decision; the rest is computed once per observation and broadcast. Every planner
sees only sensed humans (the simulator filters by range), so "visible" here means "present in
``obs.humans``".

Version 4 bounded every distance by the view range (goal distance capped, far obstacles and
humans left out), so that arenas unlike the training one give features inside its data.
Version 3 added ``cand_flow``: with version 2 the PENN's choices carried most of their heuristic
regret in the orientation term (chosen 2.3-2.4 against the heuristic minimum's 2.0-2.1 on training
seed 7), because "which human is nearest to each point of the move" is hard to learn from the
per-human columns.

Changing any of this (order, meaning, frame) means a new ``FEATURE_VERSION``: datasets and
checkpoints carry their schema and are refused when it differs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lrmpc.sim.types import Observation

FEATURE_NAME = "lrmpc-risk-features"
FEATURE_VERSION = 4
DEFAULT_K_HUMANS = 8
#: Points sampled on the move for ``cand_flow`` (the heuristic risk's ``n_samples``).
FLOW_SAMPLES = 8

_HUMAN_FIELDS = ("px", "py", "vx", "vy", "gap", "mask", "seg_gap", "seg_cos")
_HEAD = ("robot_vx", "robot_vy", "guide_dist", "goal_dist", "goal_cos", "goal_sin")
_CAND = ("cand_dx", "cand_dy", "cand_dist", "cand_cos", "cand_sin", "cand_guide_dist", "cand_min_gap", "cand_flow")
_OBST = ("obst_px", "obst_py", "obst_radius", "obst_gap", "obst_mask", "obst_seg_gap")
_N_STATIC_HUMAN = 6  # px .. mask: candidate-independent
_N_STATIC_OBST = 5


def feature_names(k_humans: int = DEFAULT_K_HUMANS) -> list[str]:
    """The column names, in order, for ``k_humans`` human slots."""
    humans = [f"human{k}_{f}" for k in range(k_humans) for f in _HUMAN_FIELDS]
    return [*_HEAD, *_CAND, *humans, *_OBST]


def feature_schema(k_humans: int = DEFAULT_K_HUMANS) -> dict:
    """The schema as plain data (JSON-serialisable): name, version, ``k_humans``, frame, names, dim."""
    if k_humans < 0:
        raise ValueError(f"k_humans must be >= 0, got {k_humans}")
    names = feature_names(k_humans)
    return {
        "name": FEATURE_NAME,
        "version": FEATURE_VERSION,
        "k_humans": int(k_humans),
        "frame": "guide",
        "names": names,
        "dim": len(names),
    }


FEATURE_SCHEMA = feature_schema()


def schema_mismatch(found: dict, expected: dict) -> str | None:
    """``None`` when two schemas describe the same features, else a one-line reason."""
    if not isinstance(found, dict):
        return f"feature schema is not a mapping: {found!r}"
    for key in ("name", "version", "k_humans", "dim"):
        if found.get(key) != expected.get(key):
            return f"feature schema {key} is {found.get(key)!r}, expected {expected.get(key)!r}"
    if list(found.get("names", [])) != list(expected["names"]):
        bad = next(
            (i for i, (a, b) in enumerate(zip(found.get("names", []), expected["names"])) if a != b),
            min(len(found.get("names", [])), len(expected["names"])),
        )
        return f"feature schema names differ from column {bad}"
    return None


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


def _scene(obs: Observation, guide, k_humans: int, view: float) -> _Scene:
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
    seen = np.hypot(*(h_pos - pos).T) <= view if len(h_pos) else np.zeros(0, bool)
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


def candidate_features(
    obs: Observation, candidates, guide, k_humans: int = DEFAULT_K_HUMANS, view_range: float | None = None
) -> np.ndarray:
    """Features ``(M, D)`` float32 of ``candidates`` ``(M, 2)`` (world frame) for one observation.

    ``guide`` ``(2,)`` is the guide waypoint (world frame). ``view_range`` m: the range ``R`` that
    bounds every distance (None: the observation's sensing range; a model trained with a shorter
    range passes its own). Columns as :data:`FEATURE_SCHEMA` (see the module docstring);
    ``D = 20 + 8 * k_humans``.
    """
    cands = np.asarray(candidates, float).reshape(-1, 2)
    view = float(obs.sensing_range if view_range is None else min(view_range, obs.sensing_range))
    sc = _scene(obs, guide, k_humans, view)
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

    humans = np.zeros((m, k_humans, len(_HUMAN_FIELDS)))
    humans[:, :, :_N_STATIC_HUMAN] = sc.humans
    humans[:, :, _N_STATIC_HUMAN] = view
    n = len(sc.near)
    if n:
        humans[:, :n, _N_STATIC_HUMAN] = gaps[:, sc.near]
        speed = np.hypot(sc.near_vel[:, 0], sc.near_vel[:, 1])
        vdir = np.where(speed[:, None] > 1e-6, sc.near_vel / np.maximum(speed, 1e-6)[:, None], 0.0)
        humans[:, :n, _N_STATIC_HUMAN + 1] = unit @ vdir.T

    obst = np.zeros((m, len(_OBST)))
    obst[:, :_N_STATIC_OBST] = sc.obst
    obst[:, _N_STATIC_OBST] = view
    if sc.obst_index is not None:
        obst[:, _N_STATIC_OBST] = gaps[:, sc.obst_index]

    out = np.empty((m, len(sc.head) + len(_CAND) + k_humans * len(_HUMAN_FIELDS) + len(_OBST)), dtype=np.float32)
    out[:, : len(sc.head)] = sc.head
    c = len(sc.head)
    out[:, c : c + len(_CAND)] = cand
    c += len(_CAND)
    width = k_humans * len(_HUMAN_FIELDS)
    out[:, c : c + width] = humans.reshape(m, width)
    out[:, c + width :] = obst
    return out
