"""Many counterfactual copies of one social-force world stepped together in one compiled kernel.

From one simulator state (robot, crowd, obstacles, arena walls), ``R`` independent rollouts run
side by side: rollout ``b`` drives the robot with a cheap tracking controller towards its own
target ``targets[b]`` for ``switch_steps`` steps (or until it is within ``arrive_tol`` of it), then
towards ``guide`` for the remaining steps; its crowd moves with the simulator's social force
(:func:`lrmpc.sim.humans._sf_kernel.social_force_step`, called from inside the kernel, so the
equations exist once) towards per-rollout goals ``goals[b]`` at per-rollout preferred speeds
``v_pref[b]`` (perturbed intents give the stochastic rollouts of the outcome label). Each step is
the simulator's :meth:`~lrmpc.sim.simulator.CrowdSim.step`: the robot's command is clipped to
``v_max``, aware humans are repelled by the robot's position at the start of the step, and
collisions use the same swept test against every human and obstacle. A rollout ends at the first
collision, when the robot reaches its goal, or after ``n_steps``.

The one difference from stepping :meth:`CrowdSim.clone` copies: a human who reaches its goal keeps
it (slowing to a stop inside the last 0.5 m) instead of drawing a new random one, since the
simulator's goal-redraw stream is not part of the state a rollout reproduces. Over a horizon of a
few seconds this is rare (a human within ``goal_tolerance`` of its goal).

Tracking controller, per step (``p`` the robot, ``x`` the current target, ``dt`` the step)::

    u = (x - p) / |x - p| * min(v_max, |x - p| / dt)

Per rollout the kernel records (all distances surface to surface, metres): ``collided``,
``min_clearance`` (the smallest clearance to any human during a step, swept, or to any obstacle at
the end of a step), the number of steps whose nearest human (swept) is closer than ``intimate``
and within ``[intimate, personal)``, the steps run, whether the goal was reached and the robot's
final position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from lrmpc.sim.humans._sf_kernel import social_force_step, swept_min_distances


@dataclass(frozen=True)
class RolloutBatch:
    """Results of :func:`rollout_batch`, one entry per rollout ``(R,)`` (``final_position (R, 2)``)."""

    collided: np.ndarray
    min_clearance: np.ndarray
    intimate_steps: np.ndarray
    personal_steps: np.ndarray
    steps: np.ndarray
    reached_goal: np.ndarray
    final_position: np.ndarray


@numba.njit(cache=True)
def _rollout_kernel(
    robot_pos,
    robot_radius,
    robot_vmax,
    robot_goal,
    goal_tol,
    targets,
    switch_steps,
    arrive_tol,
    guide,
    n_steps,
    hum_pos,
    hum_vel,
    radii,
    goals,
    v_pref,
    hv_max,
    dt,
    sf,
    aware,
    obs_c,
    obs_r,
    hx,
    hy,
    intimate,
    personal,
):
    R = targets.shape[0]
    n = hum_pos.shape[0]
    collided = np.zeros(R, np.bool_)
    cmin = np.full(R, np.inf)
    n_int = np.zeros(R, np.int64)
    n_pers = np.zeros(R, np.int64)
    steps = np.zeros(R, np.int64)
    reached = np.zeros(R, np.bool_)
    final = np.empty((R, 2))
    src_r = np.full(1 if aware else 0, robot_radius)
    goal_row = robot_goal.reshape(1, 2)
    p0 = np.empty(2)
    p1 = np.empty(2)
    src = np.empty((1 if aware else 0, 2))
    for b in range(R):
        p0[0], p0[1] = robot_pos[0], robot_pos[1]
        q = hum_pos.copy()
        w = hum_vel.copy()
        g = goals[b]
        vp = v_pref[b]
        tracking = True
        for t in range(n_steps):
            if tracking and t >= switch_steps:
                tracking = False
            tx, ty = (targets[b, 0], targets[b, 1]) if tracking else (guide[0], guide[1])
            dx, dy = tx - p0[0], ty - p0[1]
            d = math.sqrt(dx * dx + dy * dy)
            if tracking and d <= arrive_tol:
                tracking = False
                dx, dy = guide[0] - p0[0], guide[1] - p0[1]
                d = math.sqrt(dx * dx + dy * dy)
            speed = min(robot_vmax, d / dt)
            ux = dx / max(d, 1e-9) * speed
            uy = dy / max(d, 1e-9) * speed
            p1[0] = p0[0] + dt * ux
            p1[1] = p0[1] + dt * uy
            if aware:
                src[0, 0], src[0, 1] = p0[0], p0[1]
            q1, w1 = social_force_step(
                q, w, radii, g, vp, hv_max, dt,
                sf[0], sf[1], sf[2], sf[3], sf[4], sf[5], sf[6], sf[7], sf[8],
                src, src_r, obs_c, obs_r, hx, hy, True,
            )  # fmt: skip
            steps[b] += 1
            near = np.inf
            if n:
                dh = swept_min_distances(p0, p1, q, q1)
                for i in range(n):
                    near = min(near, dh[i] - radii[i] - robot_radius)
                cmin[b] = min(cmin[b], near)
                if near < 0.0:
                    collided[b] = True
            do = swept_min_distances(p0, p1, obs_c, obs_c)
            for k in range(obs_c.shape[0]):
                if do[k] < robot_radius + obs_r[k]:
                    collided[b] = True
                ex, ey = p1[0] - obs_c[k, 0], p1[1] - obs_c[k, 1]
                cmin[b] = min(cmin[b], math.sqrt(ex * ex + ey * ey) - obs_r[k] - robot_radius)
            if near < intimate:
                n_int[b] += 1
            elif near < personal:
                n_pers[b] += 1
            p0[0], p0[1] = p1[0], p1[1]
            q, w = q1, w1
            if collided[b]:
                break
            if swept_min_distances(p0, p1, goal_row, goal_row)[0] <= goal_tol:
                reached[b] = True
                break
        final[b, 0], final[b, 1] = p0[0], p0[1]
    return collided, cmin, n_int, n_pers, steps, reached, final


def rollout_batch(
    sim,
    targets,
    guide,
    *,
    switch_steps: int,
    n_steps: int,
    goals=None,
    v_pref=None,
    arrive_tol: float = 0.05,
    intimate: float = 0.45,
    personal: float = 1.2,
) -> RolloutBatch:
    """Run ``R = len(targets)`` rollouts from the current state of ``sim`` (a social-force
    :class:`~lrmpc.sim.simulator.CrowdSim`, not changed) in one kernel call (module docstring).

    ``targets`` ``(R, 2)`` m: each rollout's tracking target; ``guide`` ``(2,)`` m: where every robot
    heads after ``switch_steps`` steps; ``n_steps``: the rollout length. ``goals`` ``(R, N, 2)`` and
    ``v_pref`` ``(R, N)``: each rollout's human goals and preferred speeds (default: the simulator's
    own, the same for every rollout). ``intimate`` and ``personal``: zone radii (m, surface).
    """
    s = sim.scenario
    if s.crowd.model != "sf":
        raise ValueError("rollout_batch needs a social-force crowd")
    targets = np.ascontiguousarray(targets, float).reshape(-1, 2)
    R, n = len(targets), sim.n_humans
    goals = np.broadcast_to(sim.human_goals if goals is None else goals, (R, n, 2))
    v_pref = np.broadcast_to(sim.human_v_pref if v_pref is None else v_pref, (R, n))
    sf = s.crowd.social_force
    params = np.array([sf.tau, sf.A, sf.B, sf.lam, sf.A_obs, sf.B_obs, sf.A_wall, sf.B_wall, sf.cutoff], float)
    out = _rollout_kernel(
        np.asarray(sim.robot_position, float),
        float(s.robot.radius),
        float(s.robot.v_max),
        np.asarray(sim.robot_goal, float),
        float(s.robot.goal_tolerance),
        targets,
        int(switch_steps),
        float(arrive_tol),
        np.asarray(guide, float).reshape(2),
        int(n_steps),
        np.ascontiguousarray(sim.human_positions, float).reshape(n, 2),
        np.ascontiguousarray(sim.human_velocities, float).reshape(n, 2),
        np.ascontiguousarray(sim.human_radii, float),
        np.ascontiguousarray(goals, float),
        np.ascontiguousarray(v_pref, float),
        float(s.crowd.v_max),
        float(sim.dt),
        params,
        bool(s.crowd.aware),
        np.ascontiguousarray(sim.obstacles.centers, float).reshape(-1, 2),
        np.ascontiguousarray(sim.obstacles.radii, float),
        float(s.arena_size[0] / 2),
        float(s.arena_size[1] / 2),
        float(intimate),
        float(personal),
    )
    return RolloutBatch(*out)


def tracking_command(position, target, v_max: float, dt: float) -> np.ndarray:
    """The kernel's tracking controller for one step (module docstring): velocity ``(2,)`` m/s."""
    d = np.asarray(target, float) - np.asarray(position, float)
    dist = float(np.hypot(*d))
    return d / max(dist, 1e-9) * min(v_max, dist / dt)
