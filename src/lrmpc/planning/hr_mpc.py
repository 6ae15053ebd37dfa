"""``hr-mpc``: Heuristic-Risk MPC (paper Sec. III.A + III.E): the risk-guided MPC planner
(:mod:`lrmpc.planning.risk_mpc`) with the heuristic risk (:class:`~lrmpc.risk.model.HeuristicRisk`)
and the straight-line guide."""

from __future__ import annotations

from dataclasses import dataclass

from lrmpc.planning.risk_mpc import SOLVE_SHARE, RiskMPCConfig, RiskMPCPlanner


@dataclass(frozen=True)
class HRMPCConfig(RiskMPCConfig):
    """HR-MPC: every field of :class:`~lrmpc.planning.risk_mpc.RiskMPCConfig` with its defaults."""


class HRMPCPlanner(RiskMPCPlanner):
    """Heuristic-Risk MPC (``hr-mpc``)."""

    Config = HRMPCConfig
    name = "hr-mpc"


__all__ = ["SOLVE_SHARE", "HRMPCConfig", "HRMPCPlanner"]
