"""The one place the DCBF-MPC defaults live."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class MPCConfig:
    """DCBF-MPC (paper Sec. III.E, eqs. (a)-(e)); units m, s, m/s.

    Problem (*what* is solved):
    ``horizon`` N steps of ``dt`` s (the simulator's 0.25 s). Cost
    ``q_terminal ||x_N - target||^2 + sum_t r_control ||u_t||^2 + q_stage sum_t ||x_t - target||^2``
    (the paper's eq. (a) is ``q_stage = 0``; its ``1/2`` in the weighted norm is absorbed in the weights)
    plus ``slack_linear * s_t + slack_quadratic * s_t^2`` for the DCBF slack of the human rows of each
    stage, and ``obstacle_slack_scale`` times that for the separate slack ``z_t`` of the obstacle rows.
    DCBF ``psi(x_{t+1}) - (1 - xi) psi(x_t) + s_t >= 0`` with ``psi = ||p - o_t||^2 - eta^2`` for every
    human slot (constant-velocity prediction) and obstacle slot; ``eta = r_robot + r_other + margin``.
    Speed: ``||u_t|| <= v_max`` (the robot's). ``n_human_slots`` / ``n_obstacle_slots``: fixed slot
    counts (the NLP is built once); unused slots hold far-away dummies; with more humans than slots
    the nearest are constrained. 30 slots cover every crowd of the paper's scenarios (5-30 humans).

    Chosen values (tuned on training seeds 1-3 with HR-MPC; the table is in
    :class:`~lrmpc.planning.hr_mpc.HRMPCConfig`): N = 10 (2.5 s look-ahead; N = 8 lost a few points
    in the unaware crowds, and the DESIGN measurements favour N <= 12 for latency), ``xi = 0.3`` (0.15-0.2
    made the robot hesitate and fall back more, 0.5 let unaware humans come closer and collide
    more), ``margin = 0.15`` m (best or tied; it also absorbs constant-velocity prediction error
    within a step). ``q_terminal = 10``, ``r_control = 1``: the robot runs at ``v_max`` towards a
    target 5 m away and slows smoothly within about 2 m of the final goal.

    ``slot_priority``: which humans get the slots when there are more than ``n_human_slots``:
    ``"approach"`` (default) ranks them by the smallest predicted distance over the horizon between
    the human at constant velocity and the robot's warm-start trajectory (the shifted previous
    plan), ``"distance"`` by the current distance alone. A human keeps its slot while it stays
    selected; a slot that changes human starts from zero DCBF multipliers (IPOPT uses them).
    Measured (``benchmarks/hr_mpc_latency.py`` sequences, 30 humans, 12 slots): "approach" 28% of
    decisions fell back (6 brakes in 600), "distance" 40% (53 brakes); with all 30 humans in slots 27%.

    Solver (*how*): ``solver`` ``"fatrop"`` (default, stage-structured interior point through a raw
    ``nlpsol``) or ``"ipopt"`` (the paper's, the reference). ``max_iter`` caps iterations (fatrop's
    tail without a cap reached 0.1-1 s); ``mu_init`` is the warm-start barrier parameter.
    ``tol`` is IPOPT's tolerance (1e-6: the reference stays tight), ``fatrop_tol`` fatrop's:
    1e-4 (measured at 30 humans: median iterations 13 -> 11 and solves at the iteration cap 12% ->
    3%, fallbacks unchanged; 1e-3 saved one more iteration but fell back a little more).
    Tried and not kept (same measurement): ``max_iter`` 40 (brakes 6 -> 24) or 70 (p99 up, few
    brakes less), ``mu_init`` 1e-2 / 1e-4 (no fewer iterations, more fallbacks), fatrop
    ``bound_push = bound_frac = 1e-6`` (a shorter tail but 1.5-7x the brakes), ``acceptable_tol``
    (some solves then ran to 1000 iterations). fatrop (through CasADi 3.7) ignores the dual warm
    start ``lam_g0`` / ``lam_x0``: only the primal one matters to it.
    ``violation_tol``: a returned plan is accepted only if its own constraint violation (checked
    here, not trusted from the solver status) is below it. ``time_limit_s``: a wall-time limit per
    solve (IPOPT's ``max_wall_time``; fatrop has no time option, its time is bounded by ``max_iter``);
    a solve stopped by either returns its current point, which the acceptance check then judges.

    ``fallback_chain``: what runs, in order, when the plan is not accepted (see
    :mod:`lrmpc.planning.mpc.controller`): ``"shifted"`` previous plan, ``"relaxed"`` (this solve's
    plan of the penalised relaxation), ``"brake"`` (always last, implied).
    """

    horizon: int = 10
    dt: float = 0.25
    q_terminal: float = 10.0
    q_stage: float = 0.0
    r_control: float = 1.0
    xi: float = 0.3
    margin: float = 0.15
    slack_linear: float = 100.0
    slack_quadratic: float = 1000.0
    obstacle_slack_scale: float = 100.0
    n_human_slots: int = 30
    n_obstacle_slots: int = 2
    slot_priority: str = "approach"
    solver: str = "fatrop"
    max_iter: int = 50
    mu_init: float = 1e-3
    tol: float = 1e-6
    fatrop_tol: float = 1e-4
    violation_tol: float = 1e-4
    time_limit_s: float | None = None
    dummy_distance: float = 100.0
    fallback_chain: tuple[str, ...] = ("shifted", "relaxed", "brake")

    def __post_init__(self):
        if self.horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {self.horizon}")
        if not 0.0 < self.xi <= 1.0:
            raise ValueError(f"xi must be in (0, 1], got {self.xi}")
        if self.dt <= 0:
            raise ValueError(f"dt must be positive, got {self.dt}")
        if self.solver not in ("fatrop", "ipopt"):
            raise ValueError(f"solver must be 'fatrop' or 'ipopt', got {self.solver!r}")
        bad = set(self.fallback_chain) - {"shifted", "relaxed", "brake"}
        if bad:
            raise ValueError(f"unknown fallback {sorted(bad)[0]!r}; known: shifted, relaxed, brake")
        object.__setattr__(self, "fallback_chain", tuple(self.fallback_chain))
        if self.time_limit_s is not None and not self.time_limit_s > 0:
            raise ValueError(f"time_limit_s must be positive or None, got {self.time_limit_s}")
        if self.slot_priority not in ("approach", "distance"):
            raise ValueError(f"slot_priority must be 'approach' or 'distance', got {self.slot_priority!r}")
        if self.n_human_slots < 0 or self.n_obstacle_slots < 0:
            raise ValueError("slot counts must be >= 0")
