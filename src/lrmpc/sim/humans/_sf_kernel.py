"""Compiled (numba) social-force step used by the simulator's hot loop.

It computes exactly the same accelerations as the readable numpy reference
:func:`lrmpc.sim.humans.social_force.social_force_accelerations` (a test checks they agree to
1e-12), then integrates the velocity, clips it to ``v_max`` and integrates the position. It runs
in O(N^2) compiled loops.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, fastmath=False)
def social_force_step(
    pos,
    vel,
    radii,
    goals,
    v_pref,
    v_max,
    dt,
    tau,
    A,
    B,
    lam,
    A_obs,
    B_obs,
    A_wall,
    B_wall,
    cutoff,
    src_pos,
    src_radii,
    obs_c,
    obs_r,
    hx,
    hy,
    walls,
):
    """One explicit step of ``N`` agents; ``src_*`` ``(M, ...)`` are extra agents that repel them
    (e.g. the robot for aware humans). Returns new positions and velocities ``(N, 2)``."""
    n = pos.shape[0]
    new_pos = np.empty_like(pos)
    new_vel = np.empty_like(vel)
    for i in range(n):
        gx = goals[i, 0] - pos[i, 0]
        gy = goals[i, 1] - pos[i, 1]
        dg = math.sqrt(gx * gx + gy * gy)
        scale = v_pref[i] / max(dg, 1e-9) * min(1.0, dg / 0.5)
        ax = (gx * scale - vel[i, 0]) / tau
        ay = (gy * scale - vel[i, 1]) / tau
        sp = math.sqrt(vel[i, 0] ** 2 + vel[i, 1] ** 2)
        hdx = vel[i, 0] / max(sp, 1e-9)
        hdy = vel[i, 1] / max(sp, 1e-9)
        m = src_pos.shape[0]
        for j in range(n + m):
            if j < n:
                if j == i:
                    continue
                ox, oy, orad = pos[j, 0], pos[j, 1], radii[j]
            else:
                ox, oy, orad = src_pos[j - n, 0], src_pos[j - n, 1], src_radii[j - n]
            dx = pos[i, 0] - ox
            dy = pos[i, 1] - oy
            d = math.sqrt(dx * dx + dy * dy)
            surface = d - radii[i] - orad
            if surface < cutoff:
                nx = dx / max(d, 1e-9)
                ny = dy / max(d, 1e-9)
                cos_phi = -(hdx * nx + hdy * ny)
                w = lam + (1.0 - lam) * 0.5 * (1.0 + cos_phi)
                mag = A * math.exp(-surface / B) * w
                ax += mag * nx
                ay += mag * ny
        for k in range(obs_c.shape[0]):
            dx = pos[i, 0] - obs_c[k, 0]
            dy = pos[i, 1] - obs_c[k, 1]
            d = math.sqrt(dx * dx + dy * dy)
            surface = d - radii[i] - obs_r[k]
            mag = A_obs * math.exp(-max(surface, -1.0) / B_obs) / max(d, 1e-9)
            ax += mag * dx
            ay += mag * dy
        if walls:
            x, y, r = pos[i, 0], pos[i, 1], radii[i]
            ax += A_wall * (math.exp(-max(x + hx - r, -1.0) / B_wall) - math.exp(-max(hx - x - r, -1.0) / B_wall))
            ay += A_wall * (math.exp(-max(y + hy - r, -1.0) / B_wall) - math.exp(-max(hy - y - r, -1.0) / B_wall))
        vx = vel[i, 0] + dt * ax
        vy = vel[i, 1] + dt * ay
        s = math.sqrt(vx * vx + vy * vy)
        if s > v_max:
            vx *= v_max / s
            vy *= v_max / s
        new_vel[i, 0] = vx
        new_vel[i, 1] = vy
        new_pos[i, 0] = pos[i, 0] + dt * vx
        new_pos[i, 1] = pos[i, 1] + dt * vy
    return new_pos, new_vel


@numba.njit(cache=True)
def swept_min_distances(p0, p1, q0, q1):
    """Closest centre distance ``(N,)`` during a step between a body moving ``p0 -> p1`` ``(2,)``
    and ``N`` bodies moving ``q0 -> q1`` ``(N, 2)``, both linearly (same as
    :func:`lrmpc.sim.geometry.swept_min_distance`)."""
    n = q0.shape[0]
    out = np.empty(n)
    for i in range(n):
        rx = p0[0] - q0[i, 0]
        ry = p0[1] - q0[i, 1]
        ex = (p1[0] - q1[i, 0]) - rx
        ey = (p1[1] - q1[i, 1]) - ry
        dd = ex * ex + ey * ey
        s = 0.0
        if dd > 1e-18:
            s = min(1.0, max(0.0, -(rx * ex + ry * ey) / dd))
        cx = rx + s * ex
        cy = ry + s * ey
        out[i] = math.sqrt(cx * cx + cy * cy)
    return out


@numba.njit(cache=True)
def step_contacts(
    p0, p1, q0, q1, human_radii, robot_radius, obs_c, obs_r, goal, goal_tolerance, human_goals, human_tol2
):
    """Everything :meth:`~lrmpc.sim.simulator.CrowdSim.step` checks after a move, in one compiled call.

    The robot moves ``p0 -> p1`` ``(2,)``, the humans ``q0 -> q1`` ``(N, 2)``, linearly (the swept
    distances of :func:`swept_min_distances`). Returns ``(min_h, hit_human, hit_obstacle, reached,
    redraw)``: the smallest robot-human centre distance during the step (inf without humans);
    whether the robot's body (``robot_radius``) overlapped a human's (``human_radii`` ``(N,)``) or a
    static circle's (``obs_c`` ``(K, 2)``, ``obs_r`` ``(K,)``) at any moment; whether its centre came
    within ``goal_tolerance`` m of ``goal`` ``(2,)``; and the indices of the humans whose new position
    is closer than ``sqrt(human_tol2)`` m to their goal ``human_goals`` ``(N, 2)`` (they draw a new one).
    """
    d_h = swept_min_distances(p0, p1, q0, q1)
    min_h = np.inf
    hit_human = False
    for i in range(d_h.shape[0]):
        if d_h[i] < min_h:
            min_h = d_h[i]
        if d_h[i] < robot_radius + human_radii[i]:
            hit_human = True
    d_o = swept_min_distances(p0, p1, obs_c, obs_c)
    hit_obstacle = False
    for k in range(d_o.shape[0]):
        if d_o[k] < robot_radius + obs_r[k]:
            hit_obstacle = True
    g = goal.reshape(1, 2)
    reached = swept_min_distances(p0, p1, g, g)[0] <= goal_tolerance
    n = q1.shape[0]
    redraw = np.empty(n, np.int64)
    m = 0
    for i in range(n):
        gx = human_goals[i, 0] - q1[i, 0]
        gy = human_goals[i, 1] - q1[i, 1]
        if gx * gx + gy * gy < human_tol2:
            redraw[m] = i
            m += 1
    return min_h, hit_human, hit_obstacle, reached, redraw[:m]


@numba.njit(cache=True)
def within_range(points, center, radius):
    """``(N,)`` bool: ``||points_i - center|| <= radius`` (``points`` ``(N, 2)``, ``center`` ``(2,)``, m),
    with the same arithmetic as ``np.linalg.norm(points - center, axis=1) <= radius``."""
    n = points.shape[0]
    out = np.empty(n, np.bool_)
    for i in range(n):
        dx = points[i, 0] - center[0]
        dy = points[i, 1] - center[1]
        out[i] = math.sqrt(dx * dx + dy * dy) <= radius
    return out
