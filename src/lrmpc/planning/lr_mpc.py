"""Learned-Risk MPC (paper Sec. III): the risk-guided MPC planner (:mod:`lrmpc.planning.risk_mpc`) with
the learned risk (:class:`~lrmpc.learning.learned_risk.LearnedRisk`: PENN + Jensen-Renyi and CVaR
filters) and the Multi-RRT guide.

Two methods share this class (:mod:`lrmpc.planning.registry`): ``lr-mpc``, the flagship, with the
config's defaults (the PENN learned from outcome labels, ``src/lrmpc/models/penn_outcome.md``, and the
``"evade"`` fallback), and ``lr-mpc-paper``, the paper's recipe (the PENN learned from HR-MPC's
heuristic labels, ``src/lrmpc/models/penn.md``, and the heuristic fallback).

Thresholds ``E_delta``, ``eps``, ``mu_bar`` come from the checkpoint header (``"thresholds"``,
chosen on training seeds, see the model cards) unless the config overrides them;
``filters`` switches filters off for ablations; ``fallback`` says what happens when no candidate
survives them (see :mod:`lrmpc.learning.learned_risk`). A filter fallback counts as a fallback
(``Action.fallback``, reason ``"filter-aleatoric"`` / ``"filter-epistemic"``), as does an MPC
fallback (``"mpc-shifted"`` / ``"mpc-brake"``).
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from lrmpc.learning.learned_risk import FALLBACKS, FILTER_MODES, LearnedRisk, check_evade
from lrmpc.planning.hr_mpc import HRMPCConfig
from lrmpc.planning.risk_mpc import RiskMPCPlanner
from lrmpc.risk.filters import SELECTIONS
from lrmpc.risk.model import HeuristicRisk

#: shipped PENNs by name (``checkpoint="heuristic"``): ``outcome`` is the flagship's, learned from
#: counterfactual rollouts (``src/lrmpc/models/penn_outcome.md``), ``heuristic`` the paper's
#: (``src/lrmpc/models/penn.md``)
SHIPPED_VARIANTS = {"outcome": "penn_outcome.pt", "heuristic": "penn.pt"}
#: the shipped PENN that ``checkpoint=None`` means
DEFAULT_VARIANT = "outcome"


@dataclass(frozen=True)
class LRMPCConfig(HRMPCConfig):
    """LR-MPC: HR-MPC's guide, candidates and MPC (inherited fields) plus the learned risk.

    ``checkpoint``: a PENN checkpoint path, or the name of a shipped one (:data:`SHIPPED_VARIANTS`:
    ``"outcome"``, ``"heuristic"``); None: the flagship's ``lrmpc/models/penn_outcome.pt``.
    ``jrd_threshold`` (``E_delta``), ``cvar_eps`` (``eps``), ``cvar_threshold`` (``mu_bar``): None
    takes the checkpoint's. ``filters``: ``"both"``, ``"epistemic"``, ``"aleatoric"`` or ``"none"``.
    ``fallback``: what to do when nothing survives (``"evade"``: the move with the most clearance;
    ``"heuristic"``: the paper's, see :mod:`lrmpc.learning.learned_risk`); ``evade_horizon_s``: the
    look-ahead (s) of the ``"evade"`` fallback (None: the features' ``CV_HORIZON_S``) and
    ``evade_clearance_m`` the clearance (m) it deems enough (:class:`~lrmpc.learning.learned_risk.LearnedRisk`). ``select``: which survivor is
    taken, ``"mean"`` (the paper: the lowest mixture-mean risk) or ``"cvar"`` (the lowest worst-case
    CVaR at ``eps``: risk-averse, it prefers candidates whose risk the ensemble is sure is low).
    ``guide`` defaults to
    ``"multi-rrt"`` (the paper's LR-MPC); the risk weights (``risk``) are used by the heuristic fallback.
    """

    guide: str = "multi-rrt"
    checkpoint: str | None = None
    jrd_threshold: float | None = None
    cvar_eps: float | None = None
    cvar_threshold: float | None = None
    filters: str = "both"
    fallback: str = "evade"
    evade_horizon_s: float | None = None
    evade_clearance_m: float | None = None
    select: str = "mean"

    def __post_init__(self):
        super().__post_init__()
        if self.checkpoint is not None:
            object.__setattr__(self, "checkpoint", os.fspath(self.checkpoint))
        if self.filters not in FILTER_MODES:
            raise ValueError(f"filters must be one of {FILTER_MODES}, got {self.filters!r}")
        if self.select not in SELECTIONS:
            raise ValueError(f"select must be one of {SELECTIONS}, got {self.select!r}")
        if self.fallback not in FALLBACKS:
            raise ValueError(f"fallback must be one of {FALLBACKS}, got {self.fallback!r}")
        check_evade(self.evade_horizon_s, self.evade_clearance_m)
        if self.cvar_eps is not None and not 0 < self.cvar_eps < 1:
            raise ValueError(f"cvar_eps must be in (0, 1), got {self.cvar_eps}")


def shipped_checkpoint(variant: str = DEFAULT_VARIANT) -> Path:
    """Path of a PENN checkpoint shipped with the package (default: the flagship's
    ``lrmpc/models/penn_outcome.pt``)."""
    return Path(str(resources.files("lrmpc") / "models" / SHIPPED_VARIANTS[variant]))


def shipped_outcome_checkpoint() -> Path:
    """Path of the flagship's shipped outcome-learned PENN (``lrmpc/models/penn_outcome.pt``)."""
    return shipped_checkpoint("outcome")


def shipped_paper_checkpoint() -> Path:
    """Path of the paper recipe's shipped heuristic-label PENN (``lrmpc/models/penn.pt``)."""
    return shipped_checkpoint("heuristic")


@functools.lru_cache(maxsize=8)
def _load(path: str, mtime_ns: int):
    """``(NumpyPENN, header)`` of a checkpoint (cached per file version; the schema is checked)."""
    from lrmpc.learning.penn import load_checkpoint

    model, header = load_checkpoint(path)
    return model.numpy_predictor(), header


def load_risk_model(path=None):
    """``(NumpyPENN, header)`` for ``path`` (None: the shipped checkpoint). A checkpoint written for
    another feature schema, or any unusable file, raises :class:`~lrmpc.learning.penn.CheckpointError`
    (a ``ValueError``) whose message names the file and says what to do."""
    from lrmpc.learning.penn import CheckpointError

    if path is None or str(path) in SHIPPED_VARIANTS:
        p = shipped_checkpoint(DEFAULT_VARIANT if path is None else str(path))
    else:
        p = Path(path)
    if not p.is_file():
        where = "the shipped checkpoint" if path is None else "--checkpoint"
        raise CheckpointError(f"lr-mpc: {where} {p} does not exist")
    try:
        return _load(str(p.resolve()), p.stat().st_mtime_ns)
    except CheckpointError as exc:  # its message already says what to do (e.g. re-collect and retrain)
        raise CheckpointError(f"lr-mpc: cannot use PENN checkpoint: {exc}") from exc


class LRMPCPlanner(RiskMPCPlanner):
    """Learned-Risk MPC (``lr-mpc``, ``lr-mpc-paper``); see the module docstring."""

    Config = LRMPCConfig
    name = "lr-mpc"

    def make_risk_model(self):

        c = self.config
        penn, header = load_risk_model(c.checkpoint)
        th = header.get("thresholds") or {}
        missing = [
            k
            for k, v in (("jrd", c.jrd_threshold), ("cvar_eps", c.cvar_eps), ("cvar", c.cvar_threshold))
            if v is None and th.get(k) is None
        ]
        if missing:
            raise ValueError(
                f"lr-mpc: checkpoint has no threshold(s) {', '.join(missing)} in its header; "
                f"pass them (jrd_threshold, cvar_eps, cvar_threshold) or retrain with lrmpc train-risk"
            )

        def pick(value, key):
            return float(value if value is not None else th[key])

        return LearnedRisk(
            penn,
            header,
            jrd_threshold=pick(c.jrd_threshold, "jrd"),
            cvar_eps=pick(c.cvar_eps, "cvar_eps"),
            cvar_threshold=pick(c.cvar_threshold, "cvar"),
            filters=c.filters,
            select=c.select,
            fallback=c.fallback,
            heuristic=HeuristicRisk(c.risk),
            evade_horizon_s=c.evade_horizon_s,
            evade_clearance_m=c.evade_clearance_m,
        )
