"""The DCBF-MPC in the control loop: slots, parameters, warm start, acceptance check, fallbacks.

Never raises during :meth:`DCBFController.solve`. A plan is *accepted* (no fallback) when its own
constraint violation (checked here from the returned point, not trusted from the solver status)
is below ``violation_tol`` and its first step satisfies the *hard* DCBF (the relaxation slack of
stage 0 is not needed: ``psi(x_1) - (1 - xi) psi(x_0) >= -violation_tol`` for every slot, computed
here). With ``MPCConfig.solver = "rti"`` (one SQP step per decision, :mod:`lrmpc.planning.mpc.rti`)
the returned plan is not a converged NLP solution, and the rule is on what is executed: the step's
QP was solved, the plan is within the bounds, and its first control ``u_0`` meets its linearised
stage-0 rows, the true speed limit ``||u_0|| <= v_max``, the hard (slack-free) stage-0 rows of the
*linearised* DCBF and the hard stage-0 rows of the *true* (nonlinear) DCBF, each within
``violation_tol``. (At stage 0 the state ``x_0`` is fixed and ``psi(x_0 + dt u)`` is convex in ``u``,
so its linearisation underestimates it: the linearised row implies the true one; the true check is
the guard that does not rely on it.) A refused step gets up to ``MPCConfig.rti_retry_steps`` more
from where it ended with the stage-0 slacks fixed to 0 (a hard first step), judged by the same rule,
before the fallback chain. Otherwise the fallback chain of ``MPCConfig.fallback_chain`` runs, in order:

- ``"shifted"``: the previous accepted plan shifted by the steps since it was made, if its next
  control satisfies the hard DCBF step condition in the current scene;
- ``"relaxed"``: this solve's plan, if it satisfies the *relaxed* constraints (a solution of the
  penalised relaxation: the least-violating step the MPC found; for RTI: :meth:`DCBFController.rti_step_feasible`);
- ``"evade"``: the safest constant velocity over a short look-ahead (:func:`~lrmpc.planning.mpc.evade.evade_velocity`:
  kept clear of every slot's predicted disc for as long as some move can be, the one closest to the
  relaxation's step among those). Always available, so nothing after it runs;
- ``"brake"``: zero velocity (the single integrator stops at once). Always available.

Warm start: the humans are ranked for the slots along the previous accepted plan shifted by the
steps since it was made (the straight line to the target when there is none). An NLP solver starts
from that plan too (``MPCConfig.warm_start = "shifted"``), or from the straight line with zero
multipliers (``"straight"``); so does a real-time iteration, which linearises at that start.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from lrmpc.planning.mpc.config import MPCConfig
from lrmpc.planning.mpc.evade import evade_velocity
from lrmpc.planning.mpc.problem import (
    HEAD_SIZE,
    build_problem,
    human_eta,
    human_slot_size,
    slot_parameters,
    variable_bounds,
)
from lrmpc.sim.geometry import integrate_single_integrator


def constant_velocity(positions, velocities, horizon: int, dt: float) -> np.ndarray:
    """Positions ``(M, horizon + 1, 2)`` m of ``M`` humans at ``positions`` ``(M, 2)`` m moving at
    ``velocities`` ``(M, 2)`` m/s, at ``t = 0..horizon`` steps of ``dt`` s: ``o_t = p + t dt v``."""
    pos, vel = np.asarray(positions, float), np.asarray(velocities, float)
    t = np.arange(horizon + 1) * dt
    return pos[:, None, :] + t[None, :, None] * vel[:, None, :]


@dataclass
class MPCResult:
    """One control decision: ``velocity`` (2,), ``fallback`` (None or the kind of ``fallback_chain`` used),
    the planned ``trajectory`` ``(N+1, 2)`` and ``controls`` ``(N, 2)`` (the fallback's when it fell
    back), ``slack`` ``(N,)``, solver ``status``, ``violation``, ``solve_ms`` and ``iterations``."""

    velocity: np.ndarray
    fallback: str | None
    trajectory: np.ndarray
    controls: np.ndarray
    slack: np.ndarray = field(default_factory=lambda: np.zeros(0))
    status: str = ""
    violation: float = float("inf")
    solve_ms: float = 0.0
    iterations: int = -1
    cost: float = float("nan")


@functools.lru_cache(maxsize=16)
def _built(config: MPCConfig):
    """``(DCBFProblem, NlpSolver)`` of ``config``, built once per process: the symbolic problem and
    its ``nlpsol`` hold no state of a decision (the warm start lives in the controller), so every
    controller of the same config shares them and a new planner's first decision builds nothing."""
    problem = build_problem(config)
    if config.solver == "rti":
        from lrmpc.planning.mpc.rti import RtiSolver

        return problem, RtiSolver(problem)
    from lrmpc.planning.mpc.solver import NlpSolver

    return problem, NlpSolver(problem)


class DCBFController:
    """DCBF-MPC of ``config`` (its problem and solver shared by every controller of that config in
    the process). Call :meth:`reset` between episodes."""

    def __init__(self, config: MPCConfig | None = None):
        self.config = config if config is not None else MPCConfig()
        if self.config.dt is None:
            raise ValueError("MPCConfig.dt is None: give the control period (the observation's dt, s)")
        self.problem, self.solver = _built(self.config)
        self._stage_w = self._stage_blocks_w()
        self._shift_maps: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}
        self._n_w, self._n_g = self.problem.n_w, self.problem.n_g
        self._bounds: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        self._prev: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # w, lam_g, lam_x of the last accepted
        self._prev_age = 0  # solves since the last accepted plan
        self._slot_ids = np.full(self.config.n_human_slots, -1, dtype=np.int64)
        self._changed_slots = np.zeros(0, dtype=np.int64)

    def _stage_blocks_w(self) -> list[np.ndarray]:
        pr = self.problem
        return [np.r_[pr.x_idx[t], pr.u_idx[t], pr.s_idx[t], pr.z_idx[t]] for t in range(self.config.horizon)]

    def _shift_map(self, shift: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Index maps of the warm start shifted by ``shift`` stages: ``w[dst_w] = w_prev[src_w]`` and
        ``lam_g[dst_g] = lam_g_prev[src_g]``, stage ``t`` taking stage ``min(t + shift, N - 1)``
        (one fancy-index copy instead of a loop over the stages; cached per shift)."""
        if shift not in self._shift_maps:
            n, g = self.config.horizon, self.problem.g_stage
            src = [min(t + shift, n - 1) for t in range(n)]
            self._shift_maps[shift] = (
                np.concatenate(self._stage_w),
                np.concatenate([self._stage_w[k] for k in src]),
                np.concatenate(g),
                np.concatenate([g[k] for k in src]),
            )
        return self._shift_maps[shift]

    # ------------------------------------------------------------------ parameters
    def predictions(self, humans) -> np.ndarray:
        """Constant-velocity predicted positions ``(M, N+1, 2)`` of the sensed humans (what the MPC
        assumes unless given a prediction; :func:`constant_velocity`)."""
        return constant_velocity(humans.positions, humans.velocities, self.config.horizon, self.config.dt)

    def slot_priority(self, position, humans, trajectory=None, predictions=None) -> np.ndarray:
        """Priority ``(M,)`` of each sensed human for a slot (smaller first), by ``slot_priority``:

        - ``"approach"``: the smallest predicted surface-less distance over the horizon,
          ``min_t ||o_t - x_t|| - r_h`` for ``t = 0..N``, with the human at constant velocity
          (``o_t = position + t dt velocity``, as in the constraints) and ``x_t`` the robot's
          predicted trajectory ``(N+1, 2)`` (the warm start: the shifted previous plan, or the
          straight line to the target); without a trajectory the robot is taken as standing still;
        - ``"distance"``: the current distance ``||o_0 - x_0|| - r_h``.

        ``predictions`` ``(M, N+1, 2)``: the humans' predicted positions ``o_t`` (None: constant velocity).
        """
        c = self.config
        x0 = np.asarray(position, float)
        pos = np.asarray(humans.positions, float)
        radii = np.asarray(humans.radii, float)
        if c.slot_priority == "distance":
            return np.linalg.norm(pos - x0, axis=1) - radii
        traj = np.repeat(x0[None], c.horizon + 1, 0) if trajectory is None else np.asarray(trajectory, float)
        pred = self.predictions(humans) if predictions is None else np.asarray(predictions, float)
        return np.linalg.norm(pred[:, : len(traj)] - traj[None], axis=2).min(axis=1) - radii

    def assign_slots(self, ids: np.ndarray, priority: np.ndarray) -> np.ndarray:
        """Slot of each sensed human ``(M,)`` (-1: not constrained). The ``n_human_slots`` of
        smallest ``priority`` (:meth:`slot_priority`) are kept; a human keeps its slot while it
        stays selected. Slots whose human changed are remembered in ``self._changed_slots`` (their
        warm-start duals belonged to another human and are reset)."""
        k = self.config.n_human_slots
        slots = np.full(len(ids), -1, dtype=np.int64)
        before = self._slot_ids.copy()
        if k == 0 or len(ids) == 0:
            self._slot_ids[:] = -1
            self._changed_slots = np.flatnonzero(before != self._slot_ids)
            return slots
        chosen = np.argsort(priority, kind="stable")[:k]
        chosen_ids = set(int(i) for i in ids[chosen])
        keep = np.array([int(i) in chosen_ids for i in self._slot_ids])
        self._slot_ids[~keep] = -1
        free = list(np.flatnonzero(self._slot_ids < 0))
        where = {int(i): s for s, i in enumerate(self._slot_ids) if i >= 0}
        for j in chosen:
            hid = int(ids[j])
            if hid in where:
                slots[j] = where[hid]
            else:
                s = free.pop(0)
                self._slot_ids[s] = hid
                slots[j] = s
        self._changed_slots = np.flatnonzero(before != self._slot_ids)
        return slots

    def parameters(
        self,
        position,
        target,
        v_max,
        robot_radius,
        humans,
        obstacles,
        slots=None,
        predictions=None,
        final_approach=False,
    ) -> np.ndarray:
        """The parameter vector (layout in :mod:`lrmpc.planning.mpc.problem`); far dummies fill free
        slots. ``predictions`` ``(M, N+1, 2)``: the humans' positions at stages ``0..N`` (None:
        constant velocity, :meth:`predictions`). ``final_approach``: the target is the robot's own
        goal, so the stage cost weight ``q_goal`` is ``MPCConfig.q_goal_stage`` (else 0)."""
        c = self.config
        position = np.asarray(position, float)
        p = np.zeros(self.problem.n_p)
        p[0:2], p[2:4], p[4] = position, target, v_max
        p[5] = c.q_goal_stage if final_approach else 0.0
        n_o = c.horizon + 1
        ho = np.zeros((c.n_human_slots, n_o, 2))  # o_t per slot
        eta = np.zeros(c.n_human_slots)
        angles = np.linspace(0, 2 * np.pi, max(c.n_human_slots, 1), endpoint=False)
        ho[:, :, 0] = (position[0] + c.dummy_distance * np.cos(angles[: c.n_human_slots]))[:, None]
        ho[:, :, 1] = (position[1] + c.dummy_distance * np.sin(angles[: c.n_human_slots]))[:, None]
        if slots is not None and len(slots):
            used = slots >= 0
            s = slots[used]
            pred = self.predictions(humans) if predictions is None else np.asarray(predictions, float)
            ho[s] = pred[used]
            eta[s] = robot_radius + humans.radii[used] + c.margin
        hs = human_slot_size(c)
        p[HEAD_SIZE : HEAD_SIZE + hs * c.n_human_slots] = np.concatenate(
            [ho.reshape(c.n_human_slots, -1), eta[:, None]], 1
        ).ravel()
        op = np.zeros((c.n_obstacle_slots, 3))
        op[:, 0] = position[0] - c.dummy_distance
        op[:, 1] = position[1] - c.dummy_distance * (1 + np.arange(c.n_obstacle_slots))
        if obstacles is not None and len(obstacles) and c.n_obstacle_slots:
            d = np.linalg.norm(obstacles.centers - position, axis=1) - obstacles.radii
            near = np.argsort(d)[: c.n_obstacle_slots]
            op[: len(near), 0:2] = obstacles.centers[near]
            op[: len(near), 2] = robot_radius + obstacles.radii[near] + c.margin
        p[HEAD_SIZE + hs * c.n_human_slots :] = op.ravel()
        return p

    # ------------------------------------------------------------------ warm start
    def _initial_guess(self, position, target, v_max):
        """``(w (n_w,), lam_g (n_g,), lam_x (n_w,))``: the previous accepted plan and its multipliers
        shifted by the steps since it was made, the states re-rolled from ``position`` (m); the
        straight line (:meth:`_straight_guess`) when no plan is left."""
        pr, c = self.problem, self.config
        if self._prev is not None and self._prev_age < c.horizon:
            w_prev, lam_g_prev, lam_x_prev = self._prev
            dst_w, src_w, dst_g, src_g = self._shift_map(self._prev_age + 1)
            w, lam_x = np.empty_like(w_prev), np.empty_like(lam_x_prev)
            lam_g = np.empty_like(lam_g_prev)
            w[dst_w] = w_prev[src_w]
            lam_x[dst_w] = lam_x_prev[src_w]
            lam_g[dst_g] = lam_g_prev[src_g]
            lam_g[pr.g_init] = lam_g_prev[pr.g_init]
            # states re-rolled from the shifted controls through the dynamics, from the measured start
            x = np.asarray(position, float)
            for t in range(c.horizon):
                w[pr.x_idx[t]] = x
                x = integrate_single_integrator(x, w[pr.u_idx[t]], c.dt)
            w[pr.x_idx[c.horizon]] = x
            lam_x[pr.x_idx[c.horizon]] = 0.0
            return w, lam_g, lam_x
        return self._straight_guess(position, target, v_max)

    def _straight_guess(self, position, target, v_max):
        """``(w (n_w,), lam_g (n_g,), lam_x (n_w,))``: the straight line from ``position`` towards
        ``target`` at up to ``v_max`` m/s (slacks 0), with zero multipliers."""
        pr, c = self.problem, self.config
        w = np.zeros(self._n_w)
        d = np.asarray(target, float) - position
        dist = float(np.linalg.norm(d))
        u = d / max(dist, 1e-9) * min(v_max * 0.99, dist / (c.horizon * c.dt))
        x = np.asarray(position, float)
        for t in range(c.horizon):
            w[pr.x_idx[t]], w[pr.u_idx[t]] = x, u
            x = integrate_single_integrator(x, u, c.dt)
        w[pr.x_idx[c.horizon]] = x
        return w, np.zeros(self._n_g), np.zeros(self._n_w)

    # ------------------------------------------------------------------ solve
    def solve(
        self, position, target, v_max, robot_radius, humans, obstacles, predictions=None, final_approach=False
    ) -> MPCResult:
        """One decision. ``humans``: :class:`~lrmpc.sim.types.HumanArrays` (sensed); ``obstacles``:
        :class:`~lrmpc.sim.types.StaticObstacles`; ``predictions`` ``(M, N+1, 2)``: the humans'
        positions at stages ``0..N`` (None: constant velocity); ``final_approach``: ``target`` is
        the robot's own goal (the stage cost ``q_goal_stage`` applies). Never raises on solver trouble."""
        pr = self.problem
        position = np.asarray(position, float)
        n_h = len(humans) if humans is not None else 0
        w0, lam_g0, lam_x0 = self._initial_guess(position, target, v_max)
        if n_h:
            priority = self.slot_priority(position, humans, w0[pr.x_idx], predictions)
            slots = self.assign_slots(np.asarray(humans.ids), priority)
        else:
            slots = self.assign_slots(np.zeros(0, np.int64), np.zeros(0))
        if self.config.warm_start == "straight":  # slots ranked along the shifted plan
            w0, lam_g0, lam_x0 = self._straight_guess(position, target, v_max)
        elif len(self._changed_slots):  # another human's multipliers are no warm start for these rows
            lam_g0[pr.g_dcbf[:, self._changed_slots].ravel()] = 0.0
        p = self.parameters(
            position, target, v_max, robot_radius, humans, obstacles, slots, predictions, final_approach
        )
        if v_max not in self._bounds:  # the solvers do not write into them
            self._bounds = {v_max: variable_bounds(pr, v_max)}
        lbx, ubx = self._bounds[v_max]
        sol, viol, feasible, hard, status = self._solve_nlp(p, lbx, ubx, (w0, lam_g0, lam_x0), position, v_max)
        if hard:
            return self._accept(sol, viol, None)
        return self._fallback(sol, viol, feasible, status, position, p)

    def _solve_nlp(self, p, lbx, ubx, start, position, v_max):
        """``(solution, violation, usable, accepted, status)`` of the configured solver from ``start``
        ``(w0, lam_g0, lam_x0)``; an exception gives no solution, usable nor accepted, and its text as
        the status."""
        from lrmpc.planning.mpc.solver import max_violation

        c, pr = self.config, self.problem
        try:
            if c.solver == "rti":
                sol, feasible, hard = self._rti_solve(p, lbx, ubx, start, position, v_max)
                viol = max_violation(pr, sol.w, sol.g, lbx, ubx)
            else:
                sol = self.solver.solve(p, lbx, ubx, *start)
                viol = max_violation(pr, sol.w, sol.g, lbx, ubx)
                feasible = viol <= c.violation_tol
                hard = feasible and self.first_step_hard_ok(sol.w, sol.g)
        except Exception as exc:  # noqa: BLE001 - the control loop must never raise
            return None, float("inf"), False, False, f"exception: {exc}"[:200]
        return sol, viol, feasible, hard, sol.status

    def _fallback(self, sol, viol, feasible: bool, status: str, position, p) -> MPCResult:
        """The decision when the solution is not accepted: the first kind of ``fallback_chain`` that
        applies (the previous plan shifted, if its next step meets the hard DCBF; the usable solution
        itself, ``"relaxed"``), else braking; the previous plan ages by one step."""
        c, pr = self.config, self.problem
        solve_ms = sol.solve_ms if sol is not None else 0.0
        iterations = sol.iterations if sol is not None else -1
        for kind in c.fallback_chain:
            if kind == "shifted" and self._prev is not None and self._prev_age + 1 < c.horizon:
                u_plan = self._prev[0][pr.u_idx][self._prev_age + 1 :]
                if self.dcbf_step_ok(position, u_plan[0], p):
                    self._prev_age += 1
                    traj = [position]
                    for uu in u_plan:
                        traj.append(integrate_single_integrator(traj[-1], uu, c.dt))
                    return MPCResult(
                        velocity=u_plan[0].copy(),
                        fallback="shifted",
                        trajectory=np.array(traj),
                        controls=u_plan,
                        status=status,
                        violation=viol,
                        solve_ms=solve_ms,
                        iterations=iterations,
                    )
            elif kind == "relaxed" and feasible:
                return self._accept(sol, viol, "relaxed")
            elif kind == "evade":
                u_ref = sol.w[pr.u_idx[0]] if feasible else None
                velocity, _ = evade_velocity(c, position, p, u_ref)
                return self._held(position, velocity, "evade", status, viol, solve_ms, iterations)
        return self._held(position, np.zeros(2), "brake", status, viol, solve_ms, iterations)

    def _held(self, position, velocity, fallback, status, viol, solve_ms, iterations) -> MPCResult:
        """A fallback that holds one ``velocity`` (2,) for the step (``"evade"``, ``"brake"``): the
        previous plan ages by one step and is dropped once it has run out."""
        self._prev_age += 1
        if self._prev_age >= self.config.horizon:
            self._prev = None
        return MPCResult(
            velocity=velocity,
            fallback=fallback,
            trajectory=np.array([position, integrate_single_integrator(position, velocity, self.config.dt)]),
            controls=velocity[None],
            status=status,
            violation=viol,
            solve_ms=solve_ms,
            iterations=iterations,
        )

    def _accept(self, sol, viol, fallback) -> MPCResult:
        pr = self.problem
        self._prev, self._prev_age = (sol.w.copy(), sol.lam_g.copy(), sol.lam_x.copy()), 0
        u = sol.w[pr.u_idx]
        return MPCResult(
            velocity=u[0].copy(),
            fallback=fallback,
            trajectory=sol.w[pr.x_idx],
            controls=u,
            slack=sol.w[pr.s_idx],
            status=sol.status,
            violation=viol,
            solve_ms=sol.solve_ms,
            iterations=sol.iterations,
            cost=sol.f,
        )

    def next_shifted_control(self) -> np.ndarray | None:
        """The next control ``(2,)`` of the previous plan, consuming it (the plan ages by one step),
        or None when no plan is left. Used when a decision cannot be solved at all."""
        c, pr = self.config, self.problem
        if self._prev is None or self._prev_age + 1 >= c.horizon:
            self._prev = None
            return None
        self._prev_age += 1
        return self._prev[0][pr.u_idx][self._prev_age].copy()

    def _rti_solve(self, p, lbx, ubx, start, position, v_max):
        """``(solution, usable, accepted)`` of the RTI steps of one decision (module docstring): the
        configured steps from ``start`` ``(w0, lam_g0, lam_x0)``; if refused, up to ``rti_retry_steps``
        more from there with the stage-0 slacks fixed to 0, kept if accepted (or usable where the
        first was not)."""
        c, pr = self.config, self.problem
        warm = self._prev is not None and self._prev_age < c.horizon
        sol = self.solver.solve(p, lbx, ubx, *start, steps=c.rti_steps if warm else c.rti_cold_steps)
        feasible, hard = self._rti_checks(sol, lbx, ubx, v_max, position, p)
        if hard or not c.rti_retry_steps:
            return sol, feasible, hard
        ub0 = ubx.copy()
        ub0[[pr.s_idx[0], pr.z_idx[0]]] = 0.0
        try:
            more = self.solver.solve(p, lbx, ub0, sol.w, sol.lam_g, sol.lam_x, steps=c.rti_retry_steps)
        except Exception:  # noqa: BLE001 - keep the first steps' result
            return sol, feasible, hard
        more.solve_ms += sol.solve_ms
        more.iterations += sol.iterations
        f2, h2 = self._rti_checks(more, lbx, ubx, v_max, position, p)
        return (more, f2, h2) if h2 or (f2 and not feasible) else (sol, feasible, hard)

    def _rti_checks(self, sol, lbx, ubx, v_max, position, p) -> tuple[bool, bool]:
        """``(usable, accepted)`` of an RTI step (module docstring's rule): the true DCBF is
        evaluated here from the measured ``position`` and the executed control, not read from ``sol``."""
        if sol is None or not self.rti_step_feasible(sol, lbx, ubx, v_max):
            return False, False
        u0 = sol.w[self.problem.u_idx[0]]
        return True, self.first_step_hard_ok(sol.w, sol.g_lin) and self.dcbf_step_ok(position, u0, p)

    def rti_step_feasible(self, sol, lbx, ubx, v_max: float) -> bool:
        """An RTI step's plan is usable (``"relaxed"`` at least): its QP was solved, the plan is finite
        and within the bounds ``lbx <= w <= ubx``, and its first control meets the true speed limit
        ``||u_0|| <= v_max`` and its *linearised* stage-0 rows (both within ``violation_tol``)."""
        pr, tol = self.problem, self.config.violation_tol
        w = sol.w
        if not (sol.success and np.all(np.isfinite(w)) and np.all(np.isfinite(sol.g_lin))):
            return False
        if np.any(lbx - w > tol) or np.any(w - ubx > tol):
            return False
        rows = pr.g_stage[0]
        g0 = sol.g_lin[rows]
        if np.any(pr.lbg[rows] - g0 > tol) or np.any(g0 - pr.ubg[rows] > tol):
            return False
        return bool(np.sum(w[pr.u_idx[0]] ** 2) - v_max**2 <= tol)

    def first_step_hard_ok(self, w, g) -> bool:
        """The stage-0 DCBF rows hold without their slacks (the executed step obeys the hard DCBF)."""
        pr, k_h = self.problem, self.config.n_human_slots
        rows = pr.g_dcbf[0]
        if len(rows) == 0:
            return True
        slack = w[np.concatenate([np.full(k_h, pr.s_idx[0]), np.full(len(rows) - k_h, pr.z_idx[0])])]
        return bool(np.all(g[rows] - slack >= -self.config.violation_tol))

    def dcbf_step_ok(self, position, u, p) -> bool:
        """The hard DCBF step condition ``psi(x + dt u; o_1, eta_1) >= (1 - xi) psi(x; o_0, eta_0)`` for every
        slot (a human's ``eta_t`` from :func:`~lrmpc.planning.mpc.problem.human_eta`)."""
        c = self.config
        x = np.asarray(position, float)
        nxt = integrate_single_integrator(x, np.asarray(u, float), c.dt)
        hp, op = slot_parameters(p, c)
        o0 = np.vstack([hp[:, 0:2], op[:, 0:2]])
        o1 = np.vstack([hp[:, 2:4], op[:, 0:2]])
        eta0 = np.concatenate([hp[:, -1], op[:, 2]])
        eta1 = np.concatenate([human_eta(hp[:, -1], 1, c), op[:, 2]])
        h0 = np.sum((x - o0) ** 2, axis=1) - eta0**2
        h1 = np.sum((nxt - o1) ** 2, axis=1) - eta1**2
        return bool(np.all(h1 - (1 - c.xi) * h0 >= -c.violation_tol))
