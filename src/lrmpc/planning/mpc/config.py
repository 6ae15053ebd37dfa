"""The one place the DCBF-MPC defaults live."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class MPCConfig:
    """DCBF-MPC (paper Sec. III.E, eqs. (a)-(e)); units m, s, m/s.

    Problem (*what* is solved):
    ``horizon`` N steps of ``dt`` s (None: the observation's control period, set by the planner;
    the controller needs it resolved). Cost
    ``q_terminal ||x_N - target||^2 + sum_t r_control ||u_t||^2 + q_stage sum_t ||x_t - target||^2``
    (the paper's eq. (a) is ``q_stage = 0``; its ``1/2`` in the weighted norm is absorbed in the weights)
    plus ``slack_linear * s_t + slack_quadratic * s_t^2`` for the DCBF slack of the human rows of each
    stage, and ``obstacle_slack_scale`` times that for the separate slack ``z_t`` of the obstacle rows.
    DCBF ``psi(x_{t+1}) - (1 - xi) psi(x_t) + s_t >= 0`` with ``psi = ||p - o_t||^2 - eta^2`` for every
    human slot (constant-velocity prediction) and obstacle slot; ``eta = r_robot + r_other + margin``.
    Speed: ``||u_t|| <= v_max`` (the robot's). ``n_human_slots`` / ``n_obstacle_slots``: fixed slot
    counts (the NLP is built once); unused slots hold far-away dummies; with more humans than slots
    the ``n_human_slots`` first by ``slot_priority`` are constrained.

    ``n_human_slots = 12`` (K): measured with ``benchmarks/mpc_slots_study.py`` (HR-MPC, K = 6, 8,
    12, 16, 30, 100 episodes x 4 scenarios on training seed 5, ``max_iter`` 100; K = 8, 12, 30 on seed
    6): no K changed any episode outcome measurably against K = 30, which covers every crowd of the
    paper (seed 5: SR 93 / 93 / 92 / 93 / 92%, 392-394 of the 400 episodes ended the same way as with
    K = 30, SR difference of K = 12: 0.0 points [-1.5, +1.5], McNemar p = 1; min distance, time,
    intimate / personal entries within 0.01 m / 0.1 s / 0.3 points; seed 6: SR 94 / 94 / 94% for
    K = 8 / 12 / 30, 394 / 397 of 400 alike, K = 12: -0.2 points [-1.2, +0.5]). The tie-breaker is the worst case
    of the latency benchmark (30 humans all within 2-5 m of the robot, crossing it): K = 6 and 8 fell
    back on 3.3 / 3.7 points more decisions than K = 30 (intervals excluding 0), K = 12 and 16 on 1.6 /
    1.5 (interval from 0.0); K = 12 is the smallest of those. At 30 humans it cuts the decision
    latency from 2.9 to 2.1 ms median and from 17 to 9.6 ms p99.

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
    Measured (``benchmarks/hr_mpc_latency.py`` sequences, 30 humans, 12 slots, ``max_iter`` 50):
    "approach" 28% of decisions fell back (6 brakes in 600), "distance" 40% (53 brakes); with all 30
    humans in slots 27%. In closed loop (the study above, seed 5, K = 8 and 12) the two gave the
    same SR (90-91%, 382 of 400 episodes alike): the gain is fewer fallbacks in the dense worst case.

    Solver (*how*): ``solver`` ``"fatrop"`` (default, stage-structured interior point through a raw
    ``nlpsol``) or ``"ipopt"`` (the paper's, the reference). ``max_iter`` caps fatrop's iterations
    (its tail without a cap reached 0.1-1 s; IPOPT gets at least 100); ``mu_init`` is the warm-start
    barrier parameter. ``max_iter = 100`` (was 50): with 50, 3-15% of the dense solves stopped at the
    cap, and in closed loop that cost K = 30 5 points of SR (87 -> 92%, paired interval [+2.2, +8.0],
    seed 5) and K = 12 1.5 points (91 -> 92%, not significant); the stress-test brakes fell from
    2.3% to 0.2% of decisions at K = 12. With 12 slots an iteration costs about 0.12 ms, so the cap
    bounds a solve near 12 ms (at K = 30, 0.2 ms per iteration: p99 17 ms, over the 15 ms target).
    ``tol`` is IPOPT's tolerance (1e-6: the reference stays tight), ``fatrop_tol`` fatrop's:
    1e-4 (measured at 30 humans: median iterations 13 -> 11 and solves at the iteration cap 12% ->
    3%, fallbacks unchanged; 1e-3 saved one more iteration but fell back a little more).
    Tried and not kept (same measurement, ``max_iter`` 50): ``max_iter`` 40 (brakes 6 -> 24),
    ``mu_init`` 1e-2 / 1e-4 (no fewer iterations, more fallbacks), fatrop ``bound_push = bound_frac
    = 1e-6`` (a shorter tail but 1.5-7x the brakes), ``acceptable_tol`` (some solves then ran to
    1000 iterations). fatrop (through CasADi 3.7) ignores the dual warm
    start ``lam_g0`` / ``lam_x0``: only the primal one matters to it.
    ``violation_tol``: a returned plan is accepted only if its own constraint violation (checked
    here, not trusted from the solver status) is below it. ``time_limit_s``: a wall-time limit per
    solve (IPOPT's ``max_wall_time``; fatrop has no time option, its time is bounded by ``max_iter``);
    a solve stopped by either returns its current point, which the acceptance check then judges.

    ``jit``: compile the NLP's functions (cost, constraints and their derivatives) to C with the
    system's ``gcc`` when the solver is built (CasADi's ``jit``, ``-O2``). Off by default: it costs
    about 6 s per build (every controller, i.e. every planner instance) for about 1.3x on a fatrop
    solve at 30 humans (same iterates); worth it only for a long-lived controller (see
    ``docs/performance.md``). CasADi writes the generated C source in the working directory.

    ``fallback_chain``: what runs, in order, when the plan is not accepted (see
    :mod:`lrmpc.planning.mpc.controller`): ``"shifted"`` previous plan, ``"relaxed"`` (this solve's
    plan of the penalised relaxation), ``"brake"`` (always last, implied).
    """

    horizon: int = 10
    dt: float | None = None
    q_terminal: float = 10.0
    q_stage: float = 0.0
    r_control: float = 1.0
    xi: float = 0.3
    margin: float = 0.15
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
    jit: bool = False
    dummy_distance: float = 100.0
    fallback_chain: tuple[str, ...] = ("shifted", "relaxed", "brake")

    def __post_init__(self):
        if self.horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {self.horizon}")
        if not 0.0 < self.xi <= 1.0:
            raise ValueError(f"xi must be in (0, 1], got {self.xi}")
        if self.dt is not None and not self.dt > 0:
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
