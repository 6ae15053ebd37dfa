"""*How* the DCBF-MPC is solved: a raw CasADi ``nlpsol`` (IPOPT or fatrop) over a built problem.

Both back-ends take the same inputs (parameters, bounds, a primal-dual warm start) and return a
:class:`RawSolution`; the solver's own status is kept but never trusted alone: the caller checks
the constraint violation of the returned point (:func:`max_violation`).

CasADi consumes a ``KeyboardInterrupt`` raised inside a solve and reports a failed solve instead;
:meth:`NlpSolver.solve` raises the signal again (:mod:`lrmpc.interrupts`), so an interrupted
solve is never mistaken for a solver failure.
"""

from __future__ import annotations

import os
import tempfile
import time
from dataclasses import dataclass

import numpy as np

from lrmpc import interrupts
from lrmpc.planning.mpc.problem import DCBFProblem


@dataclass
class RawSolution:
    """One solve: primal ``w``, duals ``lam_g``/``lam_x``, constraint values ``g``, cost ``f``,
    the solver's ``status`` string and ``success`` flag, ``iterations`` and wall time ``solve_ms``."""

    w: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray
    g: np.ndarray
    f: float
    status: str
    success: bool
    iterations: int
    solve_ms: float


def solver_options(problem: DCBFProblem) -> dict:
    """The solver options of ``problem``'s config (values in :class:`MPCConfig`, why in ``docs/studies/tuning.md``). fatrop
    (through CasADi 3.7) takes the primal warm start only: it ignores ``lam_g0`` / ``lam_x0``."""
    c = problem.config
    # calc_lam_p off: the parameter multipliers (an extra Jacobian over every parameter) are never used
    common = {"expand": True, "print_time": False, "error_on_fail": False, "calc_lam_p": False}
    if c.jit:  # compiled objects go to the temporary directory; CasADi writes its C source in the working one
        common.update(
            jit=True,
            compiler="shell",
            jit_name="lrmpc_dcbf_mpc",
            jit_options={"flags": ["-O2"], "verbose": False, "directory": tempfile.gettempdir() + os.sep},
        )
    if c.solver == "ipopt":
        time_limit = {} if c.time_limit_s is None else {"max_wall_time": float(c.time_limit_s)}
        return {
            **common,
            "ipopt": {
                **time_limit,
                "print_level": 0,
                "sb": "yes",
                "max_iter": max(c.max_iter, 100),
                "tol": c.tol,
                "acceptable_tol": 1e-4,
                "mu_init": c.mu_init,
                "warm_start_init_point": "yes",
                "warm_start_bound_push": 1e-6,
                "warm_start_mult_bound_push": 1e-6,
                "warm_start_slack_bound_push": 1e-6,
                "mu_strategy": "monotone",
            },
        }
    return {
        **common,
        "structure_detection": "auto",
        "equality": list(problem.equality),
        "fatrop": {"print_level": 0, "max_iter": c.max_iter, "mu_init": c.mu_init, "tol": c.fatrop_tol},
    }


class NlpSolver:
    """A raw ``nlpsol`` of ``problem`` with the back-end ``problem.config.solver``."""

    @interrupts.unswallowed()
    def __init__(self, problem: DCBFProblem):
        import casadi as ca

        self.problem = problem
        nlp = {"x": problem.w, "p": problem.p, "f": problem.f, "g": problem.g}
        self._fn = ca.nlpsol("dcbf_mpc", problem.config.solver, nlp, solver_options(problem))
        self._lbg, self._ubg = ca.DM(problem.lbg), ca.DM(problem.ubg)  # converted once

    @interrupts.unswallowed()
    def solve(self, p, lbx, ubx, x0, lam_g0, lam_x0) -> RawSolution:
        """One solve; raises :class:`lrmpc.interrupts.Interrupted` if SIGINT/SIGTERM arrived during it."""
        t0 = time.perf_counter()
        out = self._fn(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=self._lbg, ubg=self._ubg, lam_g0=lam_g0, lam_x0=lam_x0)
        ms = (time.perf_counter() - t0) * 1e3
        stats = self._fn.stats()
        return RawSolution(
            w=np.asarray(out["x"]).ravel(),
            lam_g=np.asarray(out["lam_g"]).ravel(),
            lam_x=np.asarray(out["lam_x"]).ravel(),
            g=np.asarray(out["g"]).ravel(),
            f=float(out["f"]),
            status=str(stats.get("return_status", "")),
            success=bool(stats.get("success", False)),
            iterations=int(stats.get("iter_count", -1)),
            solve_ms=ms,
        )


def max_violation(problem: DCBFProblem, sol_w: np.ndarray, sol_g: np.ndarray, lbx, ubx) -> float:
    """Largest violation of ``lbg <= g <= ubg`` and ``lbx <= w <= ubx`` (inf if anything is non-finite)."""
    if not (np.all(np.isfinite(sol_w)) and np.all(np.isfinite(sol_g))):
        return float("inf")
    vg = np.maximum(problem.lbg - sol_g, sol_g - problem.ubg)
    vx = np.maximum(lbx - sol_w, sol_w - ubx)
    return float(max(vg.max(initial=0.0), vx.max(initial=0.0), 0.0))
