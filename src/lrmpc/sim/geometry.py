"""Kinematics and geometry shared by the simulator and the planners (the physics exists once).

All positions are metres in the world frame, velocities m/s, times s. Arrays are numpy
``float64``. Functions are vectorised over leading axes.
"""

from __future__ import annotations

import math

import numba
import numpy as np


def integrate_single_integrator(position, velocity, dt: float):
    """Omnidirectional single-integrator step ``p_{t+1} = p_t + dt * u_t``.

    Works with numpy arrays and with symbolic types that support ``+`` and ``*`` (CasADi),
    so the MPC and the simulator share one definition of the robot kinematics.
    """
    return position + dt * velocity


def clip_speed(velocity: np.ndarray, v_max) -> np.ndarray:
    """Scale each row of ``velocity`` ``(..., 2)`` so that its norm is ``<= v_max`` (scalar or ``(...,)``)."""
    velocity = np.asarray(velocity, dtype=float)
    speed = np.linalg.norm(velocity, axis=-1)
    v_max = np.asarray(v_max, dtype=float)
    scale = np.where(speed > v_max, v_max / np.maximum(speed, 1e-12), 1.0)
    return velocity * scale[..., None]


def swept_min_distance(rel_start: np.ndarray, rel_end: np.ndarray) -> np.ndarray:
    """Minimum norm of ``r(s) = rel_start + s (rel_end - rel_start)`` for ``s`` in ``[0, 1]``.

    With two bodies moving at constant velocity during a step, ``rel_start``/``rel_end``
    ``(..., 2)`` are their centre offsets at the start and end of the step, and the result
    ``(...,)`` is the closest centre distance reached *during* the step (a swept check, so
    that a fast body cannot tunnel through another between two samples).
    """
    rel_start = np.asarray(rel_start, dtype=float)
    delta = np.asarray(rel_end, dtype=float) - rel_start
    dd = np.einsum("...i,...i->...", delta, delta)
    s = np.where(dd > 1e-18, -np.einsum("...i,...i->...", rel_start, delta) / np.maximum(dd, 1e-18), 0.0)
    s = np.clip(s, 0.0, 1.0)
    closest = rel_start + s[..., None] * delta
    return np.linalg.norm(closest, axis=-1)


def pairwise_offsets(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Offsets ``a_i - b_j`` ``(N, M, 2)`` and centre distances ``(N, M)`` between point sets."""
    diff = a[:, None, :] - b[None, :, :]
    return diff, np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))


def circle_polygon(center, radius: float, n_vertices: int = 16) -> np.ndarray:
    """Counter-clockwise polygon ``(n_vertices, 2)`` that circumscribes a circle (contains it)."""
    angles = np.linspace(0.0, 2.0 * np.pi, n_vertices, endpoint=False)
    r_out = radius / np.cos(np.pi / n_vertices)
    return np.asarray(center, dtype=float) + r_out * np.stack([np.cos(angles), np.sin(angles)], axis=-1)


@numba.njit(cache=True)
def max_halfplane_violation(A, b, m, x, y):
    """``max_i (A_i . (x, y) - b_i)`` over the first ``m`` rows of ``A`` ``(M, 2)``, ``b`` ``(M,)``
    (-inf when ``m == 0``)."""
    worst = -np.inf
    for i in range(m):
        worst = max(worst, A[i, 0] * x + A[i, 1] * y - b[i])
    return worst


@numba.njit(cache=True)
def closest_in_halfplanes(A, b, m, ux, uy, tol=1e-9):
    """The 2-D QP ``argmin |v - u|^2`` s.t. ``A v <= b`` over the first ``m`` rows, solved exactly.

    At a 2-D optimum at most two conditions are active, so the candidates are ``u`` itself, its
    projection onto each condition's line and each two lines' intersection; the answer is the
    closest one meeting every condition (within ``tol``). When none does (an empty or degenerate
    set), the least violating of those candidates and ``v = 0``. Returns ``(vx, vy, violation)``,
    violation ``<= tol`` when the answer is feasible. Units are those of ``u`` (m/s for velocities).
    """
    u_viol = max_halfplane_violation(A, b, m, ux, uy)
    if u_viol <= tol:  # also m == 0 (-inf)
        return ux, uy, u_viol
    zero_viol = max_halfplane_violation(A, b, m, 0.0, 0.0)
    best_x, best_y, best_cost, best_viol = 0.0, 0.0, np.inf, 0.0
    least_x, least_y, least_viol = 0.0, 0.0, zero_viol
    for i in range(m):
        for j in range(i, m):
            if i == j:  # one active condition: the projection onto its line
                aa = A[i, 0] * A[i, 0] + A[i, 1] * A[i, 1]
                t = (A[i, 0] * ux + A[i, 1] * uy - b[i]) / aa
                cx, cy = ux - t * A[i, 0], uy - t * A[i, 1]
            else:  # two active: the lines' intersection
                det = A[i, 0] * A[j, 1] - A[i, 1] * A[j, 0]
                if abs(det) < 1e-12:
                    continue
                cx = (b[i] * A[j, 1] - A[i, 1] * b[j]) / det
                cy = (A[i, 0] * b[j] - b[i] * A[j, 0]) / det
            viol = max_halfplane_violation(A, b, m, cx, cy)
            cost = (cx - ux) ** 2 + (cy - uy) ** 2
            if viol <= tol and cost < best_cost:
                best_x, best_y, best_cost, best_viol = cx, cy, cost, viol
            if viol < least_viol:
                least_x, least_y, least_viol = cx, cy, viol
    if best_cost < np.inf:
        return best_x, best_y, best_viol
    if zero_viol <= tol:  # standing still meets them all
        return 0.0, 0.0, zero_viol
    return least_x, least_y, least_viol


@numba.njit(cache=True)
def clip_speed_2d(x, y, v_max):
    """``(x, y)`` scaled to norm ``v_max`` when longer (the scalar :func:`clip_speed`)."""
    speed = math.sqrt(x * x + y * y)
    if speed > v_max:
        return x * v_max / speed, y * v_max / speed
    return x, y


@numba.njit(cache=True)
def dcbf_halfplanes(px, py, robot_radius, centers, velocities, radii, moving, gamma, margin, dt, v_max, A, b, m):
    """Append the one-step DCBF conditions of a single-integrator robot at ``(px, py)`` (radius
    ``robot_radius`` m) against discs ``centers`` ``(K, 2)`` of ``radii`` ``(K,)`` to rows ``m..`` of
    ``A`` ``(M, 2)`` and ``b`` ``(M,)``; returns the new row count. The paper's DCBF (Eq. (5)) with one
    step, for disc ``j`` (velocity ``v_j``: ``velocities[j]`` m/s when ``moving``, else 0)::

        h_j = |p - o_j| - (R + r_j + margin),   n_j = (p - o_j) / |p - o_j|
        -n_j . u dt <= gamma h_j - n_j . v_j dt      (u the robot's velocity, m/s)

    ``h_j`` is convex in ``p``, so this linearisation implies ``h_j(next) >= (1 - gamma) h_j``. A
    disc with a NaN position or velocity (absent) is left out, and so is a condition whose
    right-hand side is at least ``v_max dt`` (met by every command within the speed limit; pass
    ``v_max = inf`` to keep every condition)."""
    for j in range(centers.shape[0]):
        ox, oy, r = centers[j, 0], centers[j, 1], radii[j]
        vx, vy = (velocities[j, 0], velocities[j, 1]) if moving else (0.0, 0.0)
        rx, ry = px - ox, py - oy
        d = math.sqrt(rx * rx + ry * ry)
        h = d - (robot_radius + r + margin)
        if not (vx == vx and vy == vy and h == h):  # absent (NaN) or no velocity
            continue
        nx, ny = rx / max(d, 1e-12), ry / max(d, 1e-12)
        rhs = gamma * h - (nx * vx + ny * vy) * dt
        if rhs >= v_max * dt:
            continue
        A[m, 0], A[m, 1] = -nx * dt, -ny * dt
        b[m] = rhs
        m += 1
    return m
