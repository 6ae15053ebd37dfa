"""The RiskModel protocol: what a risk-guided planner asks of a risk, and the heuristic that meets it.

A risk model scores candidate local waypoints ``(C, 2)`` (world frame, m) of one observation
against the guide waypoint ``p_g`` and picks one. The heuristic of paper Sec. III.A
(:class:`HeuristicRisk`) and the learned PENN with its uncertainty filters of Sec. III.D
(:class:`lrmpc.learning.learned_risk.LearnedRisk`) both meet it; the risk-guided MPC planner
(:mod:`lrmpc.planning.risk_mpc`) is the same for both.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from lrmpc.risk.heuristic import HeuristicRiskConfig, heuristic_risk
from lrmpc.sim.types import Observation


@dataclass(frozen=True)
class RiskAssessment:
    """The scores of ``C`` candidates from an ensemble of ``E`` members (``E = 1`` for a
    deterministic risk).

    ``risk`` ``(C,)``: the score that was minimised (lower is safer); ``mean`` / ``variance``
    ``(E, C)``: each member's predicted mean risk and aleatoric variance (variance 0 for a
    deterministic risk); ``choice``: the index of the chosen candidate; ``fallback``: why the model
    could not make its normal choice (None when it could); ``brake``: the model asks the robot to
    stop for this step instead of moving to any candidate; ``explanation``: model-specific arrays
    for figures and debugging (e.g. the heuristic's terms, the filters' verdicts); ``stats``: cheap
    scalars recorded for every decision (e.g. the share of candidates the epistemic filter rejected).
    """

    risk: np.ndarray
    mean: np.ndarray
    variance: np.ndarray
    choice: int
    fallback: str | None = None
    brake: bool = False
    explanation: dict = field(default_factory=dict)
    stats: dict = field(default_factory=dict)


@runtime_checkable
class RiskModel(Protocol):
    """Scores candidate waypoints of one observation (module docstring)."""

    def view_range(self, obs: Observation) -> float:
        """Radius (m) around the robot within which this model scores candidates and humans."""
        ...

    def score(self, obs: Observation, candidates: np.ndarray, guide_point: np.ndarray) -> RiskAssessment: ...


class HeuristicRisk:
    """The heuristic risk of paper Sec. III.A (:func:`~lrmpc.risk.heuristic.heuristic_risk`): the
    minimum-risk candidate is chosen; it sees everything the robot senses."""

    def __init__(self, config: HeuristicRiskConfig | None = None):
        self.config = config if config is not None else HeuristicRiskConfig()

    def view_range(self, obs: Observation) -> float:
        return float(obs.sensing_range)

    def score(self, obs: Observation, candidates: np.ndarray, guide_point: np.ndarray) -> RiskAssessment:
        r = obs.robot
        terms = heuristic_risk(self.config, r.position, r.radius, candidates, guide_point, obs.humans, obs.obstacles)
        total = terms.total
        explanation = {
            "risk_terms": {
                "path": terms.path,
                "orientation": terms.orientation,
                "goal": terms.goal,
                "direction": terms.direction,
                "collision": terms.collision,
            }
        }
        return RiskAssessment(
            total, total[None], np.zeros((1, len(total))), int(np.argmin(total)), explanation=explanation
        )
