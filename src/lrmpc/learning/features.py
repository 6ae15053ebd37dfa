"""The PENN input: one versioned feature vector per (observation, candidate waypoint, guide waypoint).

Frame. Every vector is expressed in the *guide frame*: origin at the robot, x-axis pointing from the
robot to the guide waypoint (to the goal when the guide waypoint coincides with the robot, to the
world x-axis when that coincides too). Risk does not depend on the world's orientation, so this
makes the features rotation invariant and the data go further; no world heading is stored.
Angles appear as ``(cos, sin)`` pairs, never raw (no wrap-around at +-pi).

Schema version 1 (``K = k_humans``, 8 by default, ``D = 16 + 6 K`` = 64):

==========================  ====  ==========================================================
name                        dims  meaning (metres, m/s, guide frame)
==========================  ====  ==========================================================
robot_vx, robot_vy             2  robot velocity
guide_dist                     1  distance robot -> guide waypoint (the guide lies at (d, 0))
goal_dist, goal_cos, goal_sin  3  goal: distance and bearing
cand_dx, cand_dy               2  candidate relative to the robot
cand_dist, cand_cos, cand_sin  3  candidate: distance and bearing (cos = alignment with guide)
human{k}_px, _py               2  k-th nearest sensed human (by centre distance), relative position
human{k}_vx, _vy               2  its velocity (absolute, in the guide frame)
human{k}_gap                   1  surface gap ``|p_h - p_r| - r_h - r_robot`` (negative = overlap)
human{k}_mask                  1  1 for a real human, 0 for padding (padding rows are all 0)
obst_px, obst_py               2  centre of the nearest static obstacle (by surface gap)
obst_radius                    1  its radius
obst_gap                       1  surface gap ``|c - p_r| - r_c - r_robot``
obst_mask                      1  1 when there is an obstacle, 0 otherwise (then all 0)
==========================  ====  ==========================================================

Only the ``cand_*`` columns differ between the candidates of one decision; the rest is computed
once per observation and broadcast. Every planner sees only sensed humans (the simulator filters
by range), so "visible" here means "present in ``obs.humans``".

Changing any of this (order, meaning, frame) means a new ``FEATURE_VERSION``: datasets and
checkpoints carry their schema and are refused when it differs.
"""

from __future__ import annotations

import numpy as np

from lrmpc.sim.types import Observation

FEATURE_NAME = "lrmpc-risk-features"
FEATURE_VERSION = 1
DEFAULT_K_HUMANS = 8

_HUMAN_FIELDS = ("px", "py", "vx", "vy", "gap", "mask")
_HEAD = ("robot_vx", "robot_vy", "guide_dist", "goal_dist", "goal_cos", "goal_sin")
_CAND = ("cand_dx", "cand_dy", "cand_dist", "cand_cos", "cand_sin")
_OBST = ("obst_px", "obst_py", "obst_radius", "obst_gap", "obst_mask")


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


def observation_features(
    obs: Observation, guide, k_humans: int = DEFAULT_K_HUMANS
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The candidate-independent part: ``head`` (6,), ``tail`` (6 K + 5,) float64 and the frame ``R``.

    ``head`` are the columns before the ``cand_*`` ones, ``tail`` those after; used by
    :func:`candidate_features`.
    """
    r = obs.robot
    pos = np.asarray(r.position, float)
    R = guide_frame(obs, guide)
    vel = R @ np.asarray(r.velocity, float)
    guide_rel = R @ (np.asarray(guide, float) - pos)
    goal_rel = R @ (np.asarray(r.goal, float) - pos)
    goal_dist = float(np.hypot(*goal_rel))
    goal_dir = goal_rel / goal_dist if goal_dist > 1e-9 else np.array([1.0, 0.0])
    head = np.array([vel[0], vel[1], float(np.hypot(*guide_rel)), goal_dist, goal_dir[0], goal_dir[1]])

    humans = np.zeros((k_humans, len(_HUMAN_FIELDS)))
    h = obs.humans
    if len(h) and k_humans:
        rel = (np.asarray(h.positions, float) - pos) @ R.T
        dist = np.hypot(rel[:, 0], rel[:, 1])
        order = np.argsort(dist, kind="stable")[:k_humans]
        n = len(order)
        humans[:n, 0:2] = rel[order]
        humans[:n, 2:4] = np.asarray(h.velocities, float)[order] @ R.T
        humans[:n, 4] = dist[order] - np.asarray(h.radii, float)[order] - r.radius
        humans[:n, 5] = 1.0

    obst = np.zeros(len(_OBST))
    o = obs.obstacles
    if len(o):
        rel = (np.asarray(o.centers, float) - pos) @ R.T
        gap = np.hypot(rel[:, 0], rel[:, 1]) - np.asarray(o.radii, float) - r.radius
        i = int(np.argmin(gap))
        obst[:] = [rel[i, 0], rel[i, 1], float(o.radii[i]), gap[i], 1.0]
    return head, np.concatenate([humans.reshape(-1), obst]), R


def candidate_features(obs: Observation, candidates, guide, k_humans: int = DEFAULT_K_HUMANS) -> np.ndarray:
    """Features ``(M, D)`` float32 of ``candidates`` ``(M, 2)`` (world frame) for one observation.

    ``guide`` ``(2,)`` is the guide waypoint (world frame). Columns as :data:`FEATURE_SCHEMA`
    (see the module docstring); ``D = 16 + 6 * k_humans``.
    """
    cands = np.asarray(candidates, float).reshape(-1, 2)
    head, tail, R = observation_features(obs, guide, k_humans)
    rel = (cands - np.asarray(obs.robot.position, float)) @ R.T
    dist = np.hypot(rel[:, 0], rel[:, 1])
    safe = np.where(dist > 1e-9, dist, 1.0)
    cos = np.where(dist > 1e-9, rel[:, 0] / safe, 1.0)
    sin = np.where(dist > 1e-9, rel[:, 1] / safe, 0.0)
    m = len(cands)
    out = np.empty((m, len(head) + 5 + len(tail)), dtype=np.float32)
    out[:, : len(head)] = head
    c = len(head)
    out[:, c : c + 5] = np.column_stack([rel[:, 0], rel[:, 1], dist, cos, sin])
    out[:, c + 5 :] = tail
    return out
