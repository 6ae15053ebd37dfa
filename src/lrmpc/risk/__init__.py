"""Waypoint risk: heuristic terms of HR-MPC (Sec. III.A) and candidate sampling."""

from lrmpc.risk.candidates import ring_candidates
from lrmpc.risk.heuristic import HeuristicRiskConfig, RiskTerms, heuristic_risk

__all__ = ["HeuristicRiskConfig", "RiskTerms", "heuristic_risk", "ring_candidates"]
