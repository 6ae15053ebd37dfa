"""The PENN input: one versioned feature vector per (observation, candidate waypoint, guide waypoint).

Frame. Every vector is expressed in the *guide frame*: origin at the robot, x-axis pointing from the
robot to the guide waypoint (to the goal when the guide waypoint coincides with the robot, to the
world x-axis when that coincides too). Risk does not depend on the world's orientation, so this
makes the features rotation invariant and the data go further; no world heading is stored.
Angles appear as ``(cos, sin)`` pairs, never raw (no wrap-around at +-pi).

Scale. Every distance is bounded by the *view range* ``R`` (m): the sensing range the model was
trained with (:func:`candidate_features`'s ``view_range``; None: the observation's). Obstacles (the
map) whose surface lies beyond ``R`` and humans beyond ``min(R, sensing range)`` are not in the
features, gaps are capped at ``R`` and the goal is a bearing plus a distance capped at ``R``; so the
features of any arena, of any size or shape, lie in the range of the training data. A sensor
shorter than ``R`` shows fewer humans, but the scene reads as it would to the training sensor with
nothing beyond: with nothing near, a gap is ``R``, not the shorter range (which the model would
read as something at that distance).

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

Version 5 appends the move's constant-velocity closest approach (``D = 22 + 9 K`` = 94), so
version 4's columns are its first ``20 + 8 K``:

==========================  ====  ==========================================================
cand_cv_gap                    1  the smallest surface gap, over ``t`` in ``[0, CV_HORIZON_S]``,
                                  between the robot moving to the candidate at ``v_max`` (then
                                  standing on it) and any sensed human moving at its current
                                  velocity, capped at ``R``
cand_cv_time                   1  when that smallest gap occurs, as a share of ``CV_HORIZON_S``
                                  (1 with no human)
human{k}_cv_gap                1  the same smallest gap for the k-th nearest human (``R`` for
                                  padding)
==========================  ====  ==========================================================

Padding: a missing human's or obstacle's columns are all 0 except its ``seg_gap`` and ``cv_gap``,
which are ``R`` ("nothing near the move"), as is ``cand_min_gap`` with nothing sensed.

The candidate-dependent geometry (``cand_guide_dist``, the segment gaps and cosines) is plain
geometry of the observation and the candidate, the same quantities any risk of a move depends on
(the heuristic's path and goal terms, and the rollout labels' closest approach), so the PENN need
not learn them from raw coordinates (why, measured: ``src/lrmpc/models/penn.md``).

The ``cand_*`` columns and the humans' and obstacle's ``seg_*`` columns differ between the
candidates of one decision; the rest is computed once per observation and broadcast. Every planner
sees only sensed humans (the simulator filters by range), so "visible" here means "present in
``obs.humans``".

Version 5 adds the constant-velocity closest approach of each move to the sensed humans (when a
moving human meets the move is hard to learn from relative positions and velocities; measured by
``benchmarks/decision_quality.py``).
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

import math

import numba
import numpy as np

from lrmpc.sim.geometry import swept_min_distance
from lrmpc.sim.types import Observation

FEATURE_NAME = "lrmpc-risk-features"
FEATURE_VERSION = 5
#: versions this code computes (a checkpoint or dataset of version 4 has the first 20 + 8 K columns)
SUPPORTED_VERSIONS = (4, 5)
DEFAULT_K_HUMANS = 8
#: Points sampled on the move for ``cand_flow`` (the heuristic risk's ``n_samples``).
FLOW_SAMPLES = 8
#: s: the look-ahead of the constant-velocity closest approach (``cand_cv_*``, ``human{k}_cv_gap``),
#: the outcome labels' rollout length (``OutcomeConfig.track_s + continue_s``)
CV_HORIZON_S = 3.0

_HUMAN_FIELDS = ("px", "py", "vx", "vy", "gap", "mask", "seg_gap", "seg_cos")
_HEAD = ("robot_vx", "robot_vy", "guide_dist", "goal_dist", "goal_cos", "goal_sin")
_CAND = ("cand_dx", "cand_dy", "cand_dist", "cand_cos", "cand_sin", "cand_guide_dist", "cand_min_gap", "cand_flow")
_OBST = ("obst_px", "obst_py", "obst_radius", "obst_gap", "obst_mask", "obst_seg_gap")
#: the compiled pass's layout: first candidate column, first human column, columns per human
_LAYOUT = (len(_HEAD), len(_HEAD) + len(_CAND), len(_HUMAN_FIELDS))


def feature_dim(k_humans: int = DEFAULT_K_HUMANS, version: int = FEATURE_VERSION) -> int:
    """``D``, the number of columns: ``20 + 8 k_humans`` (version 4), ``22 + 9 k_humans`` (version 5)."""
    if version not in SUPPORTED_VERSIONS:
        raise ValueError(f"feature schema version must be one of {SUPPORTED_VERSIONS}, got {version!r}")
    d = len(_HEAD) + len(_CAND) + k_humans * len(_HUMAN_FIELDS) + len(_OBST)
    return d + 2 + k_humans if version >= 5 else d


def feature_names(k_humans: int = DEFAULT_K_HUMANS, version: int = FEATURE_VERSION) -> list[str]:
    """The column names, in order, for ``k_humans`` human slots and a supported schema ``version``."""
    feature_dim(k_humans, version)  # checks the version
    humans = [f"human{k}_{f}" for k in range(k_humans) for f in _HUMAN_FIELDS]
    names = [*_HEAD, *_CAND, *humans, *_OBST]
    if version >= 5:
        names += ["cand_cv_gap", "cand_cv_time", *(f"human{k}_cv_gap" for k in range(k_humans))]
    return names


def feature_schema(k_humans: int = DEFAULT_K_HUMANS, version: int = FEATURE_VERSION) -> dict:
    """The schema as plain data (JSON-serialisable): name, version, ``k_humans``, frame, names, dim."""
    if k_humans < 0:
        raise ValueError(f"k_humans must be >= 0, got {k_humans}")
    names = feature_names(k_humans, version)
    return {
        "name": FEATURE_NAME,
        "version": int(version),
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


def compatible_schema_mismatch(found: dict, expected: dict) -> str | None:
    """Like :func:`schema_mismatch`, but a schema of another supported version (:data:`SUPPORTED_VERSIONS`)
    with the expected ``k_humans`` is accepted: this code computes its columns too."""
    version = found.get("version") if isinstance(found, dict) else None
    if version in SUPPORTED_VERSIONS and version != expected.get("version") and "k_humans" in expected:
        expected = feature_schema(int(expected["k_humans"]), version)
    return schema_mismatch(found, expected)


def candidate_features(
    obs: Observation,
    candidates,
    guide,
    k_humans: int = DEFAULT_K_HUMANS,
    view_range: float | None = None,
    version: int = FEATURE_VERSION,
) -> np.ndarray:
    """Features ``(M, D)`` float32 of ``candidates`` ``(M, 2)`` (world frame) for one observation.

    ``guide`` ``(2,)`` is the guide waypoint (world frame). ``view_range`` m: the range ``R`` that
    bounds every distance, the model's training sensing range (None: the observation's sensing
    range); obstacles are included within ``R``, humans within ``min(R, obs.sensing_range)``.
    Columns as :func:`feature_schema` of ``version`` (see the module docstring);
    ``D = 22 + 9 * k_humans`` (version 4: ``20 + 8 * k_humans``, the same first columns). One
    compiled pass over all candidates (:func:`_fill_features`).
    """
    if k_humans < 0:
        raise ValueError(f"k_humans must be >= 0, got {k_humans}")
    dim = feature_dim(k_humans, version)
    cands = _f64(candidates, 2)
    cap, seen = _ranges(obs, view_range)
    r, h, o = obs.robot, obs.humans, obs.obstacles
    out = np.empty((len(cands), dim), np.float32)
    _fill_features(
        _f64(r.position), _f64(r.velocity), float(r.radius), _f64(r.goal), _f64(guide),
        _f64(h.positions, 2), _f64(h.velocities, 2), _f64(h.radii),
        _f64(o.centers, 2), _f64(o.radii), cands, int(k_humans), cap, seen, FLOW_SAMPLES,
        float(r.v_max), CV_HORIZON_S if version >= 5 else 0.0, out,
    )  # fmt: skip
    return out


def _ranges(obs: Observation, view_range: float | None) -> tuple[float, float]:
    """The cap ``R`` (m) of every distance (``view_range``; None: the sensor's) and the range (m)
    within which humans are included (the shorter of ``R`` and the sensor's)."""
    cap = float(obs.sensing_range if view_range is None else view_range)
    return cap, min(cap, float(obs.sensing_range))


def _f64(a, width: int | None = None) -> np.ndarray:
    a = np.asarray(a, np.float64)
    return np.ascontiguousarray(a.reshape(-1) if width is None else a.reshape(-1, width))


@numba.njit(cache=True)
def _to_frame(ax, ay, x, y):
    """World vector ``(x, y)`` in the guide frame whose x-axis is the unit vector ``(ax, ay)``."""
    return ax * x + ay * y, -ay * x + ax * y


@numba.njit(cache=True)
def _cv_closest(px, py, hvx, hvy, ux, uy, t_reach, horizon):
    """Smallest centre distance (m) and its time (s) over ``[0, horizon]`` between a human at
    ``(px, py)`` moving at ``(hvx, hvy)`` and the robot at the origin moving at ``(ux, uy)`` until
    ``t_reach``, then standing: the minimum of two quadratics, each on its interval."""
    t1 = min(t_reach, horizon)
    wx, wy = hvx - ux, hvy - uy  # phase 1: the relative position is p + w t on [0, t1]
    w2 = wx * wx + wy * wy
    s = min(max(-(px * wx + py * wy) / w2, 0.0), t1) if w2 > 1e-12 else 0.0
    ex, ey = px + wx * s, py + wy * s
    best, when = ex * ex + ey * ey, s
    hx, hy = px + wx * t1, py + wy * t1  # phase 2: the robot stands, h + v (t - t1) on [t1, horizon]
    v2 = hvx * hvx + hvy * hvy
    s = min(max(-(hx * hvx + hy * hvy) / v2, 0.0), horizon - t1) if v2 > 1e-12 else 0.0
    ex, ey = hx + hvx * s, hy + hvy * s
    d2 = ex * ex + ey * ey
    if d2 < best:
        best, when = d2, t1 + s
    return math.sqrt(best), when


@numba.njit(cache=True)
def _move_cv_gaps(rel_pos, vel, reach, n, ux, uy, dist, v_max, horizon, cap, gaps):
    """The constant-velocity closest approach of one move: the robot drives a distance ``dist`` (m)
    along the unit vector ``(ux, uy)`` at ``v_max`` (m/s), then stands; the first ``n`` humans, at
    ``rel_pos`` ``(>= n, 2)`` relative to the robot (any frame) with velocities ``vel`` and ``reach``
    = their radius + the robot's, walk on. Writes each human's smallest surface gap over
    ``[0, horizon]`` s, capped at ``cap`` m, into ``gaps[:n]``; returns the smallest (``cap`` with
    none) and when it occurs (s; ``horizon`` with none)."""
    t_reach = dist / v_max if v_max > 0.0 else math.inf
    mx, my = ux * v_max, uy * v_max
    best, best_when = cap, horizon
    for i in range(n):
        dd, when = _cv_closest(rel_pos[i, 0], rel_pos[i, 1], vel[i, 0], vel[i, 1], mx, my, t_reach, horizon)
        gaps[i] = min(dd - reach[i], cap)
        if gaps[i] < best:
            best, best_when = gaps[i], when
    return best, best_when


@numba.njit(cache=True)
def _fill_cv_clearance(pos, radius, h_pos, h_vel, h_rad, cands, view, seen, v_max, horizon, out):
    """``out[m]`` (float32, as the feature column): ``cand_cv_gap`` of each of ``cands`` ``(M, 2)``
    over ``horizon`` s (world frame, see :func:`_fill_features` for the arguments)."""
    rel = np.empty((h_pos.shape[0], 2))
    vel = np.empty((h_pos.shape[0], 2))
    reach = np.empty(h_pos.shape[0])
    n = 0
    for i in range(h_pos.shape[0]):
        dx, dy = h_pos[i, 0] - pos[0], h_pos[i, 1] - pos[1]
        if math.hypot(dx, dy) <= seen:
            rel[n, 0], rel[n, 1], vel[n, 0], vel[n, 1] = dx, dy, h_vel[i, 0], h_vel[i, 1]
            reach[n] = h_rad[i] + radius
            n += 1
    gaps = np.empty(n)
    for m in range(cands.shape[0]):
        rx, ry = cands[m, 0] - pos[0], cands[m, 1] - pos[1]
        d = math.hypot(rx, ry)
        ux, uy = (rx / d, ry / d) if d > 1e-9 else (0.0, 0.0)
        out[m] = _move_cv_gaps(rel, vel, reach, n, ux, uy, d, v_max, horizon, view, gaps)[0]


@numba.njit(cache=True)
def _frame_axis(pos, goal, guide):
    """The guide frame's x-axis ``(ax, ay)``: towards the guide waypoint, else the goal, else the world's x."""
    ax, ay = guide[0] - pos[0], guide[1] - pos[1]
    n = math.hypot(ax, ay)
    if n <= 1e-9:
        ax, ay = goal[0] - pos[0], goal[1] - pos[1]
        n = math.hypot(ax, ay)
    if n > 1e-9:
        return ax / n, ay / n
    return 1.0, 0.0


@numba.njit(cache=True)
def _segment_gaps(rx, ry, all_pos, all_reach, n_all, view, gaps, dots):
    """The surface gaps of the move ``0 -> r`` to the first ``n_all`` discs (``gaps``, capped at
    ``view``; ``dots`` the products ``r . c``); returns the smallest (``view`` with none). The point of
    the move closest to ``c`` is ``s* r``, ``s* = clip(c.r / |r|^2, 0, 1)``, at ``|s* r - c|^2 =
    |c|^2 - s* (2 c.r - s* |r|^2)``."""
    mm = rx * rx + ry * ry
    min_gap = view
    for i in range(n_all):
        cx, cy = all_pos[i, 0], all_pos[i, 1]
        dot = rx * cx + ry * cy
        dots[i] = dot
        s = min(max(dot / max(mm, 1e-18), 0.0), 1.0) if mm > 1e-18 else 0.0
        g = min(math.sqrt(max(cx * cx + cy * cy - s * (2.0 * dot - s * mm), 0.0)) - all_reach[i], view)
        gaps[i] = g
        min_gap = min(min_gap, g)  # each gap is capped at R: R with nothing sensed
    return min_gap


@numba.njit(cache=True)
def _flow(n_h, flow_samples, p2, dots, hv, ux, uy):
    """``cand_flow``: the mean of ``exp(-cos)`` to the velocity of the human nearest to each of
    ``flow_samples`` points of the move (1 without humans)."""
    if n_h == 0:
        return 1.0
    acc = 0.0
    for k in range(1, flow_samples + 1):
        # q = s r, s = k / S: |q - p|^2 = |p|^2 - 2 s p.r + s^2 |r|^2, the last term the same for all
        two_s = 2.0 * (k / flow_samples)
        j, best_d2 = 0, np.inf
        for i in range(n_h):
            d2 = p2[i] - two_s * dots[i]
            if d2 < best_d2:
                j, best_d2 = i, d2
        speed = math.sqrt(hv[j, 0] * hv[j, 0] + hv[j, 1] * hv[j, 1])
        cos = (hv[j, 0] * ux + hv[j, 1] * uy) / max(speed, 1e-9) if speed > 1e-6 else 0.0
        acc += math.exp(-cos)
    return acc / flow_samples


@numba.njit(cache=True)
def _human_slots(row, c_hum, k_humans, near, all_pos, hv, dist, all_reach, gaps, vdir, ux, uy, view):
    """The ``k_humans`` human blocks of one row from column ``c_hum``, nearest first (module
    docstring: a missing human's block is 0 but its ``seg_gap``, which is ``view``)."""
    n_near = near.shape[0]
    for j in range(k_humans):
        c = c_hum + _LAYOUT[2] * j
        if j < n_near:
            i = near[j]
            row[c], row[c + 1], row[c + 2], row[c + 3] = all_pos[i, 0], all_pos[i, 1], hv[i, 0], hv[i, 1]
            row[c + 4], row[c + 5] = dist[i] - all_reach[i], 1.0
            row[c + 6], row[c + 7] = gaps[i], ux * vdir[j, 0] + uy * vdir[j, 1]
        else:
            row[c : c + 8] = 0.0
            row[c + 6] = view


@numba.njit(cache=True)
def _fill_features(
    pos, vel, radius, goal, guide, h_pos, h_vel, h_rad, o_cen, o_rad, cands, k_humans, view, seen, flow_samples,
    v_max, cv_horizon, out,
):  # fmt: skip
    """Write the features of ``cands`` ``(M, 2)`` into ``out`` ``(M, D)`` (module docstring): world-frame
    robot position / velocity / goal and guide waypoint ``(2,)``, radius (m); humans ``h_pos``,
    ``h_vel`` ``(H, 2)``, ``h_rad`` ``(H,)``; obstacles ``o_cen`` ``(O, 2)``, ``o_rad`` ``(O,)``;
    ``k_humans`` human slots; ``view``: the cap ``R`` (m) of every distance and the range within
    which obstacles are included; ``seen`` (m): the range within which humans are included;
    ``flow_samples`` points per move for ``cand_flow``; ``v_max`` (m/s) and ``cv_horizon`` (s) of the
    constant-velocity closest approach, whose columns (version 5) are written when
    ``cv_horizon > 0`` (``D = 22 + 9 k_humans``, else ``20 + 8 k_humans``)."""
    ax, ay = _frame_axis(pos, goal, guide)
    vx, vy = _to_frame(ax, ay, vel[0], vel[1])
    gx, gy = _to_frame(ax, ay, guide[0] - pos[0], guide[1] - pos[1])
    qx, qy = _to_frame(ax, ay, goal[0] - pos[0], goal[1] - pos[1])
    goal_dist = math.hypot(qx, qy)
    if goal_dist > 1e-9:
        qcos, qsin = qx / goal_dist, qy / goal_dist
    else:
        qcos, qsin = 1.0, 0.0

    # every sensed human within R (first), then every obstacle whose surface is within R, in the frame
    n_h_all, n_o_all = h_pos.shape[0], o_cen.shape[0]
    all_pos = np.empty((n_h_all + n_o_all, 2))
    all_reach = np.empty(n_h_all + n_o_all)
    hv = np.empty((n_h_all, 2))
    dist = np.empty(n_h_all)
    n_h = 0
    for i in range(n_h_all):
        dx, dy = h_pos[i, 0] - pos[0], h_pos[i, 1] - pos[1]
        if math.hypot(dx, dy) <= seen:
            all_pos[n_h, 0], all_pos[n_h, 1] = _to_frame(ax, ay, dx, dy)
            all_reach[n_h] = h_rad[i] + radius
            hv[n_h, 0], hv[n_h, 1] = _to_frame(ax, ay, h_vel[i, 0], h_vel[i, 1])
            dist[n_h] = math.hypot(all_pos[n_h, 0], all_pos[n_h, 1])
            n_h += 1
    near = np.argsort(dist[:n_h], kind="mergesort")[:k_humans]  # stable: nearest first
    n_near = near.shape[0]
    n_all, obst, best, obst_radius = n_h, -1, np.inf, 0.0
    for i in range(n_o_all):
        cx, cy = _to_frame(ax, ay, o_cen[i, 0] - pos[0], o_cen[i, 1] - pos[1])
        d = math.hypot(cx, cy)
        if d - o_rad[i] <= view:
            all_pos[n_all, 0], all_pos[n_all, 1] = cx, cy
            all_reach[n_all] = o_rad[i] + radius
            if d - all_reach[n_all] < best:
                best, obst, obst_radius = d - all_reach[n_all], n_all, o_rad[i]
            n_all += 1

    # the direction of each near human's velocity (0 for a standing one)
    vdir = np.zeros((n_near, 2))
    for j in range(n_near):
        i = near[j]
        speed = math.hypot(hv[i, 0], hv[i, 1])
        if speed > 1e-6:
            vdir[j, 0], vdir[j, 1] = hv[i, 0] / speed, hv[i, 1] / speed
    # |p_h|^2 of the humans, for the nearest-human search of cand_flow
    p2 = np.empty(n_h)
    for i in range(n_h):
        p2[i] = all_pos[i, 0] ** 2 + all_pos[i, 1] ** 2

    c_cand, c_hum = _LAYOUT[0], _LAYOUT[1]  # first column of the candidate and of the human block
    c_obst = c_hum + _LAYOUT[2] * k_humans
    gaps, dots, cv_gaps = np.empty(n_all), np.empty(n_all), np.empty(n_h)
    for m in range(cands.shape[0]):
        row = out[m]
        rx, ry = _to_frame(ax, ay, cands[m, 0] - pos[0], cands[m, 1] - pos[1])
        d = math.hypot(rx, ry)
        if d > 1e-9:
            ux, uy = rx / d, ry / d
            ccos, csin = ux, uy
        else:
            ux, uy, ccos, csin = 0.0, 0.0, 1.0, 0.0
        # segment gaps: the point of the move 0 -> r closest to c is s* r, s* = clip(c.r / |r|^2, 0, 1),
        # at |s* r - c|^2 = |c|^2 - s* (2 c.r - s* |r|^2)
        min_gap = _segment_gaps(rx, ry, all_pos, all_reach, n_all, view, gaps, dots)
        flow = _flow(n_h, flow_samples, p2, dots, hv, ux, uy)

        row[0], row[1], row[2], row[3] = vx, vy, math.hypot(gx, gy), min(goal_dist, view)
        row[4], row[5] = qcos, qsin
        row[c_cand], row[c_cand + 1], row[c_cand + 2], row[c_cand + 3] = rx, ry, d, ccos
        row[c_cand + 4], row[c_cand + 5] = csin, math.hypot(gx - rx, gy - ry)
        row[c_cand + 6], row[c_cand + 7] = min_gap, flow
        _human_slots(row, c_hum, k_humans, near, all_pos, hv, dist, all_reach, gaps, vdir, ux, uy, view)
        if obst >= 0:
            row[c_obst], row[c_obst + 1] = all_pos[obst, 0], all_pos[obst, 1]
            row[c_obst + 2], row[c_obst + 3], row[c_obst + 4] = obst_radius, best, 1.0
            row[c_obst + 5] = gaps[obst]
        else:
            row[c_obst : c_obst + 5] = 0.0
            row[c_obst + 5] = view
        if cv_horizon > 0.0:  # version 5: the constant-velocity closest approach of the move
            c_cv = c_obst + len(_OBST)
            cv_min, cv_when = _move_cv_gaps(all_pos, hv, all_reach, n_h, ux, uy, d, v_max, cv_horizon, view, cv_gaps)
            row[c_cv], row[c_cv + 1] = cv_min, cv_when / cv_horizon
            for j in range(k_humans):
                row[c_cv + 2 + j] = cv_gaps[near[j]] if j < n_near else view


def cv_clearance(obs: Observation, candidates, horizon_s: float = CV_HORIZON_S, view_range: float | None = None):
    """``(M,)`` float64: the clearance (m) of the move to each of ``candidates`` ``(M, 2)`` (world
    frame), capped at the view range ``R``: the smaller of

    - the column ``cand_cv_gap`` over ``[0, horizon_s]`` s instead of the schema's ``CV_HORIZON_S``:
      the smallest surface gap between the robot driving to the candidate at ``v_max`` and then
      standing, and any sensed human within ``min(R, sensing range)`` walking on at its current
      velocity;
    - the smallest surface gap between the straight move and any static obstacle."""
    if not horizon_s > 0:
        raise ValueError(f"horizon_s must be > 0 s, got {horizon_s}")
    cands = _f64(candidates, 2)
    view, seen = _ranges(obs, view_range)
    r, h, o = obs.robot, obs.humans, obs.obstacles
    out = np.empty(len(cands), np.float32)
    _fill_cv_clearance(
        _f64(r.position), float(r.radius), _f64(h.positions, 2), _f64(h.velocities, 2), _f64(h.radii),
        cands, view, seen, float(r.v_max), float(horizon_s), out,
    )  # fmt: skip
    gap = out.astype(np.float64)
    if len(o.centers):
        centres = np.asarray(o.centers, float)[:, None]  # (O, 1, 2)
        nearest = swept_min_distance(r.position - centres, cands[None] - centres)  # (O, M): move to centre
        obstacle_gap = nearest - np.asarray(o.radii, float)[:, None] - r.radius
        gap = np.minimum(gap, np.minimum(obstacle_gap.min(axis=0), view))
    return gap
