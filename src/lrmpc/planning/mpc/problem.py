"""*What* the DCBF-MPC solves: the stage-ordered NLP, built once as CasADi expressions.

Decision vector ``w`` (stage order, as fatrop's structure detection needs it)::

    w = [x_0, u_0, s_0, z_0,  x_1, u_1, s_1, z_1,  ...,  x_{N-1}, u_{N-1}, s_{N-1}, z_{N-1},  x_N]

with states ``x_t`` (2,) (robot position), controls ``u_t`` (2,) (velocity), and two DCBF slacks
declared among that stage's controls: ``s_t >= 0`` shared by the human rows and ``z_t >= 0`` by the
static-obstacle rows (penalised ``obstacle_slack_scale`` times harder, so that crowd pressure can
never buy a step into a wall: a shared slack did exactly that in tuning). Constraints ``g``, per stage ``t``:
the dynamics gap ``x_{t+1} - f(x_t, u_t) = 0`` (2 rows), at ``t = 0`` the initial-state equality
``x_0 - x_init = 0`` (2 rows), then the stage's DCBF rows written through the dynamics so that they
use only ``(x_t, u_t, s_t)``::

    psi(f(x_t, u_t); o_{t+1}) - (1 - xi) psi(x_t; o_t) + s_t >= 0     (one row per slot; z_t for obstacles)

then the speed row ``||u_t||^2 - v_max^2 <= 0``. A human row's ``psi`` uses the stage's safety
distance (:func:`human_eta`: ``eta`` unless ``MPCConfig.margin_growth`` widens it with the stage).
``f`` is the simulator's :func:`~lrmpc.sim.geometry.integrate_single_integrator` (one definition of
the kinematics).

Parameter vector ``p``: ``x_init`` (2), ``target`` (2), ``v_max`` (1), ``q_goal`` (1, the weight of
the final-approach stage cost, see :class:`~lrmpc.planning.mpc.config.MPCConfig`), then per human slot its
predicted positions ``o_0, ..., o_N`` (``2 (N + 1)``) and ``eta`` (1), and per obstacle slot
``center (2), eta (1)``. The prediction is the caller's: the controller fills in the
constant-velocity one, ``o_t = position + t dt velocity``, unless it is given per-stage positions
(the privileged oracle's true future, :mod:`lrmpc.planning.oracle`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lrmpc import interrupts
from lrmpc.planning.mpc.barriers import CircleBarrier, dcbf_residual
from lrmpc.planning.mpc.config import MPCConfig
from lrmpc.sim.geometry import integrate_single_integrator

NX, NU = 2, 4  # state (position), control (velocity + two slacks)


@dataclass
class DCBFProblem:
    """The symbolic NLP and its index layout (numpy index arrays into ``w`` and ``g``)."""

    config: MPCConfig
    w: object  # casadi SX (n_w,)
    p: object  # casadi SX (n_p,)
    f: object  # casadi SX scalar cost
    g: object  # casadi SX (n_g,)
    lbg: np.ndarray
    ubg: np.ndarray
    equality: list
    x_idx: np.ndarray  # (N+1, 2) indices of x_t in w
    u_idx: np.ndarray  # (N, 2)
    s_idx: np.ndarray  # (N,) human-row slack
    z_idx: np.ndarray  # (N,) obstacle-row slack
    g_stage: list  # per stage t: indices of its rows in g (init rows excluded)
    g_init: np.ndarray  # (2,) indices of the initial-state rows
    g_dcbf: np.ndarray  # (N, K+M) indices of the DCBF rows
    n_p: int

    @property
    def n_w(self) -> int:
        return int(self.w.shape[0])

    @property
    def n_g(self) -> int:
        return int(self.g.shape[0])


def human_slot_size(config: MPCConfig) -> int:
    """Parameters per human slot: ``o_0 .. o_N`` (2 each) and ``eta``."""
    return 2 * (config.horizon + 1) + 1


def human_eta(eta, stage: int, config: MPCConfig):
    """A human slot's safety distance at ``stage`` (m): ``eta + margin_growth stage dt`` (the
    parameter ``eta`` itself when ``margin_growth`` is 0, so the paper's rows are built unchanged).
    Works on CasADi symbols and on numpy arrays."""
    return eta + config.margin_growth * stage * config.dt if config.margin_growth else eta


#: parameters before the slots: ``x_init`` (2), ``target`` (2), ``v_max`` (1), ``q_goal`` (1)
HEAD_SIZE = 6


def parameter_size(config: MPCConfig) -> int:
    return HEAD_SIZE + human_slot_size(config) * config.n_human_slots + 3 * config.n_obstacle_slots


def slot_parameters(p: np.ndarray, config: MPCConfig) -> tuple[np.ndarray, np.ndarray]:
    """The slot blocks of a parameter vector ``p``: human slots ``(K, 2 (N + 1) + 1)`` (``o_0 .. o_N``,
    ``eta``) and obstacle slots ``(M, 3)`` (``center``, ``eta``)."""
    hs, k_h = human_slot_size(config), config.n_human_slots
    hp = p[HEAD_SIZE : HEAD_SIZE + hs * k_h].reshape(k_h, hs)
    return hp, p[HEAD_SIZE + hs * k_h :].reshape(-1, 3)


@interrupts.unswallowed()  # CasADi's symbolic operations swallow a KeyboardInterrupt
def build_problem(config: MPCConfig) -> DCBFProblem:
    """Build the NLP of ``config`` (once; everything scene-dependent is a parameter)."""
    import casadi as ca

    c = config
    n, k_h, k_o = c.horizon, c.n_human_slots, c.n_obstacle_slots
    n_p = parameter_size(c)
    p = ca.SX.sym("p", n_p)
    x_init, target, v_max, q_goal = p[0:2], p[2:4], p[4], p[5]
    slots = _slot_symbols(p, c)
    xs = [ca.SX.sym(f"x{t}", NX) for t in range(n + 1)]
    us = [ca.SX.sym(f"u{t}", 2) for t in range(n)]
    ss = [ca.SX.sym(f"s{t}") for t in range(n)]
    zs = [ca.SX.sym(f"z{t}") for t in range(n)]
    g = _Rows()
    g_stage, g_dcbf = [], np.zeros((n, k_h + k_o), int)
    g_init = np.zeros(2, int)
    cost = 0
    for t in range(n):
        x, u, s, z = xs[t], us[t], ss[t], zs[t]
        x_next = integrate_single_integrator(x, u, c.dt)
        rows = [g.add(xs[t + 1] - x_next, 0.0, 0.0, True)]
        if t == 0:
            g_init[:] = g.add(x - x_init, 0.0, 0.0, True)
        dcbf = _stage_dcbf(x, x_next, t, slots, s, z, c)
        if dcbf:
            idx = g.add(ca.vertcat(*dcbf), 0.0, np.inf, False)
            g_dcbf[t] = idx
            rows.append(idx)
        rows.append(g.add(ca.sumsqr(u) - v_max**2, -np.inf, 0.0, False))
        g_stage.append(np.concatenate(rows))
        cost = _add_stage_cost(cost, x, u, s, z, target, q_goal, c)
    cost = cost + c.q_terminal * ca.sumsqr(xs[n] - target)
    x_idx, u_idx, s_idx, z_idx = _w_layout(n)
    return DCBFProblem(
        config=c,
        w=ca.vertcat(*[v for t in range(n) for v in (xs[t], us[t], ss[t], zs[t])], xs[n]),
        p=p,
        f=cost,
        g=ca.vertcat(*g.parts),
        lbg=np.array(g.lbg),
        ubg=np.array(g.ubg),
        equality=g.eq,
        x_idx=x_idx,
        u_idx=u_idx,
        s_idx=s_idx,
        z_idx=z_idx,
        g_stage=g_stage,
        g_init=g_init,
        g_dcbf=g_dcbf,
        n_p=n_p,
    )


def _slot_symbols(p, c: MPCConfig) -> tuple[list, list, list, list]:
    """The slot parts of the parameter symbol ``p``: each human slot's predicted positions ``o_0 ..
    o_N`` and ``eta``, each obstacle slot's centre and ``eta``."""
    n, k_h, k_o = c.horizon, c.n_human_slots, c.n_obstacle_slots
    hs, h0 = human_slot_size(c), HEAD_SIZE
    ho = [[p[h0 + hs * j + 2 * t : h0 + 2 + hs * j + 2 * t] for t in range(n + 1)] for j in range(k_h)]  # o_t, slot j
    he = [p[h0 + hs * j + hs - 1] for j in range(k_h)]
    base = h0 + hs * k_h
    oc = [p[base + 3 * j : base + 3 * j + 2] for j in range(k_o)]
    oe = [p[base + 3 * j + 2] for j in range(k_o)]
    return ho, he, oc, oe


def _w_layout(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The indices in ``w`` (module docstring's stage order) of ``x_t`` ``(N+1, 2)``, ``u_t`` ``(N, 2)``,
    ``s_t`` and ``z_t`` ``(N,)``: stage ``t`` starts at ``6 t``."""
    start = 6 * np.arange(n + 1)
    x_idx = np.stack([start, start + 1], axis=1)
    u_idx = np.stack([start[:n] + 2, start[:n] + 3], axis=1)
    return x_idx, u_idx, start[:n] + 4, start[:n] + 5


class _Rows:
    """The constraint rows ``g`` as they are added, with their bounds and equality flags."""

    def __init__(self):
        self.parts, self.lbg, self.ubg, self.eq = [], [], [], []
        self.count = 0

    def add(self, expr, lo: float, hi: float, is_eq: bool) -> np.ndarray:
        """Append the rows of ``expr`` with bounds ``[lo, hi]``; returns their indices in ``g``."""
        rows = int(expr.shape[0])
        self.parts.append(expr)
        self.lbg.extend([lo] * rows)
        self.ubg.extend([hi] * rows)
        self.eq.extend([is_eq] * rows)
        idx = np.arange(self.count, self.count + rows)
        self.count += rows
        return idx


def _stage_dcbf(x, x_next, t: int, slots, s, z, c: MPCConfig) -> list:
    """Stage ``t``'s DCBF residuals through the dynamics (module docstring): one per human slot
    (slack ``s``, the stage's safety distance), then one per obstacle slot (slack ``z``)."""
    barrier = CircleBarrier()
    ho, he, oc, oe = slots
    dcbf = []
    for j in range(len(ho)):
        h_now = barrier.h(x, ho[j][t], human_eta(he[j], t, c))
        dcbf.append(dcbf_residual(h_now, barrier.h(x_next, ho[j][t + 1], human_eta(he[j], t + 1, c)), c.xi, s))
    for j in range(len(oc)):
        dcbf.append(dcbf_residual(barrier.h(x, oc[j], oe[j]), barrier.h(x_next, oc[j], oe[j]), c.xi, z))
    return dcbf


def _add_stage_cost(cost, x, u, s, z, target, q_goal, c: MPCConfig):
    """``cost`` plus stage ``(x, u, s, z)``'s terms: control effort, the slack penalties (obstacle slack
    ``obstacle_slack_scale`` times harder), and the stage costs to ``target`` when configured."""
    import casadi as ca

    k = c.obstacle_slack_scale
    cost = cost + c.r_control * ca.sumsqr(u)
    cost = cost + c.slack_linear * (s + k * z) + c.slack_quadratic * (s**2 + k * z**2)
    if c.q_stage:
        cost = cost + c.q_stage * ca.sumsqr(x - target)
    if c.q_goal_stage:  # built only when configured: with 0 the NLP is the paper's eq. (a) exactly
        cost = cost + q_goal * ca.sumsqr(x - target)
    return cost


def variable_bounds(problem: DCBFProblem, v_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Box bounds on ``w``: ``|u| <= v_max`` per axis, ``s, z >= 0``, states free."""
    lbx, ubx = np.full(problem.n_w, -np.inf), np.full(problem.n_w, np.inf)
    lbx[problem.u_idx.ravel()], ubx[problem.u_idx.ravel()] = -v_max, v_max
    lbx[problem.s_idx], ubx[problem.s_idx] = 0.0, np.inf
    lbx[problem.z_idx], ubx[problem.z_idx] = 0.0, np.inf
    return lbx, ubx
