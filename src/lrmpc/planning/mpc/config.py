"""The one place the DCBF-MPC defaults live."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: where an NLP solve starts (``MPCConfig.warm_start``)
WARM_STARTS = ("shifted", "straight")


@dataclass(frozen=True)
class MPCConfig:
    """DCBF-MPC (paper Sec. III.E, eqs. (a)-(e)); units m, s, m/s.

    Problem (*what* is solved):
    ``horizon`` N steps of ``dt`` s (None: the observation's control period, set by the planner;
    the controller needs it resolved). Cost
    ``q_terminal ||x_N - target||^2 + sum_t r_control ||u_t||^2 + q_stage sum_t ||x_t - target||^2``
    ``+ q_goal sum_t ||x_t - target||^2`` (sums over ``t = 0 .. N-1``; positions in m, so the weights
    are per m^2 and per (m/s)^2; the paper's eq. (a) is ``q_stage = q_goal = 0``, its ``1/2`` in the
    weighted norm absorbed in the weights)
    plus ``slack_linear * s_t + slack_quadratic * s_t^2`` for the DCBF slack of the human rows of each
    stage, and ``obstacle_slack_scale`` times that for the separate slack ``z_t`` of the obstacle rows.
    DCBF ``psi(x_{t+1}) - (1 - xi) psi(x_t) + s_t >= 0`` with ``psi = ||p - o_t||^2 - eta^2`` for every
    human slot (constant-velocity prediction) and obstacle slot; ``eta = r_robot + r_other + margin``.
    ``margin_growth`` m/s widens a human's disc with the lead time of the prediction: at stage ``t``
    its ``eta_t = eta + margin_growth t dt`` (a prediction's error grows with how far ahead it looks;
    0, the default and the paper's, keeps ``eta`` and builds exactly the paper's rows).
    ``q_goal`` is the *final-approach* stage cost: ``q_goal = q_goal_stage`` when the target is the
    robot's own goal (the caller says so: ``final_approach``), 0 otherwise. It is a parameter of the
    NLP, so one solver serves both; with ``q_goal_stage = 0`` the term is not built at all (the
    paper's set-up, ``lrmpc reproduce``: the registry's ``paper_options``). Without it the MPC plans
    to reach the goal at the end of its horizon and slows down over the last ``v_max N dt`` m; with
    it the robot drives on and stops at the goal.
    Speed: ``||u_t|| <= v_max`` (the robot's). ``n_human_slots`` / ``n_obstacle_slots``: fixed slot
    counts (the NLP is built once); unused slots hold far-away dummies; with more humans than slots
    the ``n_human_slots`` first by ``slot_priority`` are constrained.

    ``slot_priority``: which humans get the slots when there are more than ``n_human_slots``:
    ``"approach"`` (default) ranks them by the smallest predicted distance over the horizon between
    the human at constant velocity and the robot's warm-start trajectory (the shifted previous
    plan), ``"distance"`` by the current distance alone. A human keeps its slot while it stays
    selected; a slot that changes human starts from zero DCBF multipliers (IPOPT uses them).

    Solver (*how*): ``solver`` ``"fatrop"`` (default, stage-structured interior point through a raw
    ``nlpsol``), ``"ipopt"`` (the paper's, the reference) or ``"rti"`` (real-time iteration: no NLP
    solve, ``rti_steps`` SQP steps per decision from the ``warm_start`` on a condensed convex QP,
    :mod:`lrmpc.planning.mpc.rti`; ``rti_cold_steps`` steps, stopping once converged, when there is
    no previous plan; when a step is refused, up to
    ``rti_retry_steps`` more from where it ended (0: none) before the fallbacks; its acceptance rule
    is in :mod:`lrmpc.planning.mpc.controller`; ``time_limit_s`` does not apply, the steps bound it). ``max_iter`` caps fatrop's iterations
    (IPOPT gets at least 100); ``mu_init`` is the warm-start
    barrier parameter. ``tol`` is IPOPT's tolerance, ``fatrop_tol`` fatrop's. fatrop (through
    CasADi 3.7) ignores the dual warm start ``lam_g0`` / ``lam_x0``: only the primal one matters to it.
    ``warm_start``: where a solve (fatrop, IPOPT, RTI) starts: ``"shifted"`` (default), the
    previous accepted plan shifted by the steps since it was made, with its multipliers (the straight
    line when there is none); ``"straight"``, the straight line towards the target at up to
    ``v_max`` with zero multipliers, every decision. Either way the slots are ranked along the
    shifted plan (``slot_priority``).
    What each costs in NLP iterations: ``docs/performance.md`` (decision time against crowd size).
    ``violation_tol``: a returned plan is accepted only if its own constraint violation (checked
    here, not trusted from the solver status) is below it. ``time_limit_s``: a wall-time limit per
    solve (IPOPT's ``max_wall_time``; fatrop has no time option, its time is bounded by ``max_iter``);
    a solve stopped by either returns its current point, which the acceptance check then judges.

    ``jit``: compile the NLP's functions (cost, constraints and their derivatives) to C with the
    system's ``gcc`` when the solver is built (CasADi's ``jit``, ``-O2``). Off by default: compiling
    costs time once per process and config (the solver is shared) and pays off only for a long-lived
    process (measured in ``docs/performance.md``). CasADi writes the generated C source in the working
    directory. ``rti`` ignores it (its functions are evaluated through CasADi's buffer interface).

    ``fallback_chain``: what runs, in order, when the plan is not accepted (see
    :mod:`lrmpc.planning.mpc.controller`): ``"shifted"`` previous plan, ``"relaxed"`` (this solve's
    plan of the penalised relaxation), ``"evade"`` (the safest constant velocity, never fails),
    ``"brake"`` (always last, implied). The evasive step looks ``evade_horizon_s`` s ahead at most,
    over ``evade_directions`` headings and ``evade_speeds`` speeds up to ``v_max`` (and standing
    still); why these values and what it changes: ``docs/studies/evade.md``.

    Why the defaults are what they are (horizon, ``xi``, ``margin``, the stage costs, slot count and
    priority, solver caps and tolerances), with the commands that measured it: ``docs/studies/tuning.md``.
    """

    horizon: int = 10
    dt: float | None = None
    q_terminal: float = 10.0
    q_stage: float = 0.0
    q_goal_stage: float = 3.0
    r_control: float = 1.0
    xi: float = 0.3
    margin: float = 0.15
    margin_growth: float = 0.0
    slack_linear: float = 100.0
    slack_quadratic: float = 1000.0
    obstacle_slack_scale: float = 100.0
    n_human_slots: int = 12
    n_obstacle_slots: int = 2
    slot_priority: str = "approach"
    solver: str = "fatrop"
    max_iter: int = 100
    mu_init: float = 1e-3
    tol: float = 1e-6
    fatrop_tol: float = 1e-4
    violation_tol: float = 1e-4
    time_limit_s: float | None = None
    warm_start: str = "shifted"
    jit: bool = False
    dummy_distance: float = 100.0
    fallback_chain: tuple[str, ...] = ("shifted", "relaxed", "brake")
    rti_steps: int = 1
    rti_cold_steps: int = 10
    rti_retry_steps: int = 3
    evade_horizon_s: float = 2.0
    evade_directions: int = 16
    evade_speeds: int = 4

    def __post_init__(self):
        if self.horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {self.horizon}")
        if not 0.0 < self.xi <= 1.0:
            raise ValueError(f"xi must be in (0, 1], got {self.xi}")
        if self.dt is not None and not self.dt > 0:
            raise ValueError(f"dt must be positive, got {self.dt}")
        if self.solver not in ("fatrop", "ipopt", "rti"):
            raise ValueError(f"solver must be 'fatrop', 'ipopt' or 'rti', got {self.solver!r}")
        if self.warm_start not in WARM_STARTS:
            raise ValueError(f"warm_start must be one of {WARM_STARTS}, got {self.warm_start!r}")
        if not (self.evade_horizon_s > 0 and self.evade_directions >= 1 and self.evade_speeds >= 1):
            raise ValueError(
                "evade_horizon_s must be > 0 s and evade_directions, evade_speeds >= 1, got "
                f"{self.evade_horizon_s}, {self.evade_directions}, {self.evade_speeds}"
            )
        if self.rti_retry_steps < 0:
            raise ValueError(f"rti_retry_steps must be >= 0, got {self.rti_retry_steps}")
        if self.rti_steps < 1 or self.rti_cold_steps < 1:
            raise ValueError(f"rti_steps and rti_cold_steps must be >= 1, got {self.rti_steps}, {self.rti_cold_steps}")
        bad = set(self.fallback_chain) - {"shifted", "relaxed", "evade", "brake"}
        if bad:
            raise ValueError(f"unknown fallback {sorted(bad)[0]!r}; known: shifted, relaxed, evade, brake")
        object.__setattr__(self, "fallback_chain", tuple(self.fallback_chain))
        if self.time_limit_s is not None and not self.time_limit_s > 0:
            raise ValueError(f"time_limit_s must be positive or None, got {self.time_limit_s}")
        if self.slot_priority not in ("approach", "distance"):
            raise ValueError(f"slot_priority must be 'approach' or 'distance', got {self.slot_priority!r}")
        if not self.margin_growth >= 0:
            raise ValueError(f"margin_growth must be >= 0 m/s, got {self.margin_growth!r}")
        if not (self.q_stage >= 0 and self.q_goal_stage >= 0):
            raise ValueError(f"q_stage and q_goal_stage must be >= 0, got {self.q_stage}, {self.q_goal_stage}")
        if self.n_human_slots < 0 or self.n_obstacle_slots < 0:
            raise ValueError("slot counts must be >= 0")


def is_final_approach(targets, goal) -> np.ndarray:
    """Whether each target ``(..., 2)`` m is the robot's ``goal`` ``(2,)`` (within 1 um): where the
    MPC's final-approach stage cost ``q_goal_stage`` applies. Returns a bool array of shape ``(...)``."""
    return np.linalg.norm(np.asarray(targets, float) - np.asarray(goal, float), axis=-1) < 1e-6
