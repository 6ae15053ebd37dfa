"""Compiled (numba) social-force step used by the simulator's hot loop.

It computes exactly the same accelerations as the readable numpy reference
:func:`lrmpc.sim.humans.social_force.social_force_accelerations` (a test checks they agree to
1e-12), then integrates the velocity, clips it to ``v_max`` and integrates the position, in O(N^2)
compiled loops. :func:`crowd_step` is the simulator's whole step (robot, humans, contacts) in one
call that writes into arrays the caller allocates: a compiled function that returns a new array
pays for building a Python array object per result, which costs more than the arithmetic at a
few humans.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def _goal_force_and_heading(i, pos, vel, goals, v_pref, tau):
    """Agent ``i``'s goal relaxation ``(v0 e - v) / tau`` (slowing down inside the last 0.5 m) and its
    unit heading: ``(ax, ay, hx, hy)``."""
    gx = goals[i, 0] - pos[i, 0]
    gy = goals[i, 1] - pos[i, 1]
    dg = math.sqrt(gx * gx + gy * gy)
    scale = v_pref[i] / max(dg, 1e-9) * min(1.0, dg / 0.5)
    ax = (gx * scale - vel[i, 0]) / tau
    ay = (gy * scale - vel[i, 1]) / tau
    sp = math.sqrt(vel[i, 0] ** 2 + vel[i, 1] ** 2)
    return ax, ay, vel[i, 0] / max(sp, 1e-9), vel[i, 1] / max(sp, 1e-9)


@numba.njit(cache=True, inline="always")
def _add_agent_force(ax, ay, dx, dy, r_i, r_j, hdx, hdy, A, B, lam, cutoff):
    """``(ax, ay)`` plus the anisotropic repulsion ``A exp(-surface / B) w(phi) n`` of one agent at the
    offset ``(dx, dy)`` (from it to the agent, m), radii ``r_i``, ``r_j``, heading ``(hdx, hdy)``;
    nothing beyond ``cutoff`` m of surface distance."""
    d = math.sqrt(dx * dx + dy * dy)
    surface = d - r_i - r_j
    if surface < cutoff:
        nx = dx / max(d, 1e-9)
        ny = dy / max(d, 1e-9)
        cos_phi = -(hdx * nx + hdy * ny)
        w = lam + (1.0 - lam) * 0.5 * (1.0 + cos_phi)
        mag = A * math.exp(-surface / B) * w
        ax += mag * nx
        ay += mag * ny
    return ax, ay


@numba.njit(cache=True, inline="always")
def _add_static_forces(ax, ay, x, y, r, obs_c, obs_r, A_obs, B_obs, A_wall, B_wall, hx, hy, walls):
    """``(ax, ay)`` plus the repulsion of the static circles ``obs_c`` ``(K, 2)``, ``obs_r`` ``(K,)`` and,
    with ``walls``, of the arena's four walls at ``|x| = hx``, ``|y| = hy``, on an agent at ``(x, y)``
    of radius ``r`` (surface distances floored at -1 m)."""
    for k in range(obs_c.shape[0]):
        dx = x - obs_c[k, 0]
        dy = y - obs_c[k, 1]
        d = math.sqrt(dx * dx + dy * dy)
        surface = d - r - obs_r[k]
        mag = A_obs * math.exp(-max(surface, -1.0) / B_obs) / max(d, 1e-9)
        ax += mag * dx
        ay += mag * dy
    if walls:
        ax += A_wall * (math.exp(-max(x + hx - r, -1.0) / B_wall) - math.exp(-max(hx - x - r, -1.0) / B_wall))
        ay += A_wall * (math.exp(-max(y + hy - r, -1.0) / B_wall) - math.exp(-max(hy - y - r, -1.0) / B_wall))
    return ax, ay


@numba.njit(cache=True, inline="always")
def _integrate_into(i, ax, ay, pos, vel, dt, v_max, new_pos, new_vel):
    """Explicit step of agent ``i``: ``v' = v + dt a`` clipped to ``v_max``, ``p' = p + dt v'``."""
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


@numba.njit(cache=True, fastmath=False)
def social_force_into(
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
    new_pos,
    new_vel,
):
    """:func:`social_force_step` writing into the given ``new_pos``, ``new_vel`` ``(N, 2)`` (which
    must not alias ``pos``/``vel``). Returns nothing."""
    n = pos.shape[0]
    for i in range(n):
        x, y, r = pos[i, 0], pos[i, 1], radii[i]
        ax, ay, hdx, hdy = _goal_force_and_heading(i, pos, vel, goals, v_pref, tau)
        for j in range(n):
            if j != i:
                ax, ay = _add_agent_force(
                    ax, ay, x - pos[j, 0], y - pos[j, 1], r, radii[j], hdx, hdy, A, B, lam, cutoff
                )
        for j in range(src_pos.shape[0]):
            dx, dy = x - src_pos[j, 0], y - src_pos[j, 1]
            ax, ay = _add_agent_force(ax, ay, dx, dy, r, src_radii[j], hdx, hdy, A, B, lam, cutoff)
        ax, ay = _add_static_forces(ax, ay, x, y, r, obs_c, obs_r, A_obs, B_obs, A_wall, B_wall, hx, hy, walls)
        _integrate_into(i, ax, ay, pos, vel, dt, v_max, new_pos, new_vel)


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
    new_pos = np.empty_like(pos)
    new_vel = np.empty_like(vel)
    social_force_into(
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
        new_pos,
        new_vel,
    )
    return new_pos, new_vel


@numba.njit(cache=True, inline="always")
def _swept(p0x, p0y, p1x, p1y, q0x, q0y, q1x, q1y):
    """Closest centre distance during a step of two bodies moving ``p0 -> p1`` and ``q0 -> q1``."""
    rx = p0x - q0x
    ry = p0y - q0y
    ex = (p1x - q1x) - rx
    ey = (p1y - q1y) - ry
    dd = ex * ex + ey * ey
    s = 0.0
    if dd > 1e-18:
        s = min(1.0, max(0.0, -(rx * ex + ry * ey) / dd))
    cx = rx + s * ex
    cy = ry + s * ey
    return math.sqrt(cx * cx + cy * cy)


@numba.njit(cache=True)
def swept_min_distances(p0, p1, q0, q1):
    """Closest centre distance ``(N,)`` during a step between a body moving ``p0 -> p1`` ``(2,)``
    and ``N`` bodies moving ``q0 -> q1`` ``(N, 2)``, both linearly (same as
    :func:`lrmpc.sim.geometry.swept_min_distance`)."""
    n = q0.shape[0]
    out = np.empty(n)
    for i in range(n):
        out[i] = _swept(p0[0], p0[1], p1[0], p1[1], q0[i, 0], q0[i, 1], q1[i, 0], q1[i, 1])
    return out


@numba.njit(cache=True)
def contacts_into(
    p0, p1, q0, q1, human_radii, robot_radius, obs_c, obs_r, goal, goal_tolerance, human_goals, human_tol2, redraw
):
    """:func:`step_contacts` writing the redraw indices into ``redraw`` ``(>= N,)`` int64; returns
    ``(min_h, hit_human, hit_obstacle, reached, m)`` with ``redraw[:m]`` the indices."""
    p0x, p0y, p1x, p1y = p0[0], p0[1], p1[0], p1[1]
    min_h = np.inf
    hit_human = False
    for i in range(q0.shape[0]):
        d = _swept(p0x, p0y, p1x, p1y, q0[i, 0], q0[i, 1], q1[i, 0], q1[i, 1])
        if d < min_h:
            min_h = d
        if d < robot_radius + human_radii[i]:
            hit_human = True
    hit_obstacle = False
    for k in range(obs_c.shape[0]):
        if _swept(p0x, p0y, p1x, p1y, obs_c[k, 0], obs_c[k, 1], obs_c[k, 0], obs_c[k, 1]) < robot_radius + obs_r[k]:
            hit_obstacle = True
    reached = _swept(p0x, p0y, p1x, p1y, goal[0], goal[1], goal[0], goal[1]) <= goal_tolerance
    m = 0
    for i in range(q1.shape[0]):
        gx = human_goals[i, 0] - q1[i, 0]
        gy = human_goals[i, 1] - q1[i, 1]
        if gx * gx + gy * gy < human_tol2:
            redraw[m] = i
            m += 1
    return min_h, hit_human, hit_obstacle, reached, m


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
    redraw = np.empty(q1.shape[0], np.int64)
    min_h, hit_human, hit_obstacle, reached, m = contacts_into(
        p0, p1, q0, q1, human_radii, robot_radius, obs_c, obs_r, goal, goal_tolerance, human_goals, human_tol2, redraw
    )
    return min_h, hit_human, hit_obstacle, reached, redraw[:m]


# Layout of the ``params`` row of :func:`crowd_step` (see :func:`crowd_step_params`).
N_PARAMS = 16


def crowd_step_params(scenario) -> np.ndarray:
    """The scalars of :func:`crowd_step` for ``scenario`` as one ``(N_PARAMS,)`` float64 row:
    ``[v_max, dt, tau, A, B, lam, A_obs, B_obs, A_wall, B_wall, cutoff, hx, hy, robot_radius,
    goal_tolerance, human_tol2, walls]`` (the crowd's speed limit m/s, the step s, the social-force
    parameters, the arena's half extents m, the robot's radius and goal tolerance m, the humans'
    squared goal tolerance m^2, 1 when the arena has walls that repel the humans, else 0)."""
    c, sf, r = scenario.crowd, scenario.crowd.social_force, scenario.robot
    row = [c.v_max, scenario.dt, sf.tau, sf.A, sf.B, sf.lam, sf.A_obs, sf.B_obs, sf.A_wall, sf.B_wall, sf.cutoff]
    row += [scenario.arena_size[0] / 2, scenario.arena_size[1] / 2, r.radius, r.goal_tolerance, c.goal_tolerance**2]
    row += [1.0 if scenario.walls else 0.0]
    return np.array(row, float)


@numba.njit(cache=True, fastmath=False)
def crowd_step(p0, v, params, pos, vel, radii, goals, v_pref, obs_c, obs_r, robot_goal, mode, out, redraw):
    """One whole simulator step in a single compiled call, writing into one preallocated array.

    ``out`` ``(2 N + 1, 2)``: rows ``0..N-1`` the humans' new positions, ``N..2N-1`` their new
    velocities, ``2N`` the robot's new position ``p1 = p0 + dt v`` (``(2,)`` m, m/s; the single
    integrator of :func:`lrmpc.sim.geometry.integrate_single_integrator`). ``mode`` 0: the humans
    ``pos``/``vel`` ``(N, 2)`` take the step of :func:`social_force_step` (unaware of the robot);
    1: the same with the robot at ``p0`` as an extra repelling agent (aware humans); 2: the first
    ``2 N`` rows already hold the humans' next state (a replay or ORCA crowd) and are only read.
    Then the checks of :func:`step_contacts`, with the redraw indices written into ``redraw``
    ``(>= N,)``. ``params``: :func:`crowd_step_params`. Returns ``(min_h, hit_human, hit_obstacle,
    reached, m)``, ``redraw[:m]`` the humans that draw a new goal."""
    n = pos.shape[0]
    new_pos, new_vel, p1 = out[:n], out[n : 2 * n], out[2 * n]
    dt = params[1]
    p1[0] = p0[0] + dt * v[0]
    p1[1] = p0[1] + dt * v[1]
    if mode != 2:
        m_src = 1 if mode == 1 else 0  # the robot, or no extra agent (views, nothing allocated)
        src_pos = p0.reshape(1, 2)[:m_src]
        src_radii = params[13 : 13 + m_src]
        social_force_into(
            pos,
            vel,
            radii,
            goals,
            v_pref,
            params[0],
            dt,
            params[2],
            params[3],
            params[4],
            params[5],
            params[6],
            params[7],
            params[8],
            params[9],
            params[10],
            src_pos,
            src_radii,
            obs_c,
            obs_r,
            params[11],
            params[12],
            params[16] != 0.0,
            new_pos,
            new_vel,
        )
    return contacts_into(
        p0, p1, pos, new_pos, radii, params[13], obs_c, obs_r, robot_goal, params[14], goals, params[15], redraw
    )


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


@numba.njit(cache=True)
def accept_points(u, low, span, obs_c, obs_thr, avoid, avoid_dist, min_sep2, spaced, points, k):
    """Rejection step of the simulator's point sampler: the candidates ``low + span * u_i``
    (``u`` ``(C, 2)`` uniform draws, ``low``/``span`` ``(2,)`` m), in order, are written into
    ``points[k:]`` ``(n, 2)`` while there is room if their centre distance is ``>= obs_thr``
    ``(K,)`` from every obstacle centre ``obs_c`` ``(K, 2)`` and ``>= avoid_dist`` from every
    ``avoid`` ``(A, 2)`` point, and (``spaced``) their squared distance to every accepted point is
    not below ``min_sep2``. Returns the new count ``k``."""
    n = points.shape[0]
    for i in range(u.shape[0]):
        if k == n:
            break
        x = low[0] + span[0] * u[i, 0]
        y = low[1] + span[1] * u[i, 1]
        ok = True
        for j in range(obs_c.shape[0]):
            dx = x - obs_c[j, 0]
            dy = y - obs_c[j, 1]
            if not math.sqrt(dx * dx + dy * dy) >= obs_thr[j]:
                ok = False
                break
        if ok:
            for j in range(avoid.shape[0]):
                dx = x - avoid[j, 0]
                dy = y - avoid[j, 1]
                if not math.sqrt(dx * dx + dy * dy) >= avoid_dist:
                    ok = False
                    break
        if ok and spaced:
            for j in range(k):
                dx = points[j, 0] - x
                dy = points[j, 1] - y
                if dx * dx + dy * dy < min_sep2:
                    ok = False
                    break
        if ok:
            points[k, 0] = x
            points[k, 1] = y
            k += 1
    return k
