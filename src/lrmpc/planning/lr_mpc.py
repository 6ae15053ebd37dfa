"""``lr-mpc``: Learned-Risk MPC (paper Sec. III, the project's headline method).

Each decision, on top of HR-MPC (:class:`~lrmpc.planning.hr_mpc.HRMPCPlanner`, whose guide,
candidate sampling and DCBF-MPC controller are reused as they are):

1. the guide (Multi-RRT by default, paper Sec. III.C) gives the waypoint ``p_g``;
2. HR-MPC's candidate waypoints (rings in the sensing field, plus ``p_g``);
3. their features (:func:`lrmpc.learning.features.candidate_features`) go through the PENN in one
   batch on the torch-free :class:`~lrmpc.learning.penn.NumpyPENN` path -> ``mu, var`` ``(E, C)``;
4. the epistemic filter (Jensen-Renyi divergence ``<= E_delta``), the aleatoric filter (worst-case
   CVaR at level ``eps`` ``<= mu_bar``) and the minimum mixture-mean risk among the survivors
   (:func:`lrmpc.risk.filters.filter_candidates`);
5. the chosen waypoint is the DCBF-MPC's target; its first control is the command.

Thresholds ``E_delta``, ``eps``, ``mu_bar`` come from the checkpoint header (``"thresholds"``,
chosen on training seeds, see ``benchmarks/lr_mpc_thresholds.py`` and ``src/lrmpc/models/penn.md``)
unless the config overrides them; ``filters`` switches filters off for ablations.

When no candidate survives both filters (``fallback``):

- ``"heuristic"`` (default): HR-MPC's heuristic-risk choice, i.e. what the PENN was trained to
  imitate, computed only in that case. The PENN is unsure or sees risk everywhere, so we fall back
  to the model-free rule it learned from.
- ``"filter"``: the filters' own defined fallback (lowest worst-case CVaR, see filters).
- ``"brake"``: stop (zero velocity) for this step.

A filter fallback **counts as a fallback**: ``Action.fallback`` is True (with ``fallback_reason``
``"filter-aleatoric"`` / ``"filter-epistemic"``), as when the MPC itself falls back (reason
``"mpc-shifted"`` / ``"mpc-brake"``): in both cases the planner could not make its normal decision.
The benchmark's fallback rate therefore includes both; the explanation tells them apart.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from lrmpc.planning.base import Action
from lrmpc.planning.hr_mpc import HRMPCConfig, HRMPCPlanner
from lrmpc.risk.filters import SELECTIONS
from lrmpc.sim.types import Observation

FALLBACKS = ("heuristic", "filter", "brake")
FILTER_MODES = ("both", "epistemic", "aleatoric", "none")
SHIPPED_CHECKPOINT = "penn.pt"


@dataclass(frozen=True)
class LRMPCConfig(HRMPCConfig):
    """LR-MPC: HR-MPC's guide, candidates and MPC (inherited fields) plus the learned risk.

    ``checkpoint``: a PENN checkpoint path (None: the one shipped in ``lrmpc/models/penn.pt``).
    ``jrd_threshold`` (``E_delta``), ``cvar_eps`` (``eps``), ``cvar_threshold`` (``mu_bar``): None
    takes the checkpoint's. ``filters``: ``"both"``, ``"epistemic"``, ``"aleatoric"`` or ``"none"``.
    ``fallback``: what to do when nothing survives (module docstring). ``select``: which survivor is
    taken, ``"mean"`` (the paper: the lowest mixture-mean risk) or ``"cvar"`` (the lowest worst-case
    CVaR at ``eps``: risk-averse, it prefers candidates whose risk the ensemble is sure is low; on
    training seed 3 it was 1-4 s slower with more zone entries, see ``src/lrmpc/models/penn.md``). ``guide`` defaults to
    ``"multi-rrt"`` (the paper's LR-MPC); the risk weights (``risk``) are used by the heuristic fallback.
    """

    guide: str = "multi-rrt"
    checkpoint: str | None = None
    jrd_threshold: float | None = None
    cvar_eps: float | None = None
    cvar_threshold: float | None = None
    filters: str = "both"
    fallback: str = "heuristic"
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
        if self.cvar_eps is not None and not 0 < self.cvar_eps < 1:
            raise ValueError(f"cvar_eps must be in (0, 1), got {self.cvar_eps}")


def shipped_checkpoint() -> Path:
    """Path of the PENN checkpoint shipped with the package (``lrmpc/models/penn.pt``)."""
    return Path(str(resources.files("lrmpc") / "models" / SHIPPED_CHECKPOINT))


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

    p = Path(path) if path is not None else shipped_checkpoint()
    if not p.is_file():
        where = "the shipped checkpoint" if path is None else "--checkpoint"
        raise CheckpointError(f"lr-mpc: {where} {p} does not exist")
    try:
        return _load(str(p.resolve()), p.stat().st_mtime_ns)
    except CheckpointError as exc:  # its message already says what to do (e.g. re-collect and retrain)
        raise CheckpointError(f"lr-mpc: cannot use PENN checkpoint: {exc}") from exc


class LRMPCPlanner(HRMPCPlanner):
    """Learned-Risk MPC (``lr-mpc``); see the module docstring."""

    Config = LRMPCConfig
    name = "lr-mpc"

    def __init__(self, config: LRMPCConfig | None = None):
        super().__init__(config)
        c = self.config
        self.penn, self.header = load_risk_model(c.checkpoint)
        th = self.header.get("thresholds") or {}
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
        self.jrd_threshold = float(c.jrd_threshold if c.jrd_threshold is not None else th["jrd"])
        self.cvar_eps = float(c.cvar_eps if c.cvar_eps is not None else th["cvar_eps"])
        self.cvar_threshold = float(c.cvar_threshold if c.cvar_threshold is not None else th["cvar"])
        self.k_humans = int(self.header["feature_schema"]["k_humans"])

    def assess(self, obs: Observation, candidates: np.ndarray, guide_point: np.ndarray):
        """PENN + filters for ``candidates`` ``(C, 2)``: ``(FilterResult, mu (E, C), var (E, C))``."""
        from lrmpc.learning.features import candidate_features
        from lrmpc.risk.filters import filter_candidates

        feats = candidate_features(obs, candidates, guide_point, self.k_humans)
        mu, var = self.penn.predict(feats)
        mode = self.config.filters
        jrd = self.jrd_threshold if mode in ("both", "epistemic") else None
        cvar = self.cvar_threshold if mode in ("both", "aleatoric") else None
        return filter_candidates(mu, var, jrd, self.cvar_eps, cvar, self.config.select), mu, var

    def act(self, obs: Observation, *, explain: bool = False) -> Action:
        r = obs.robot
        controller = self._controller_for(obs.dt)
        guide_point, guide_path = self.guide.waypoint(obs)
        guide_point = np.asarray(guide_point, float)
        cands = self.candidates(obs, guide_point)
        f, mu, var = self.assess(obs, cands, guide_point)
        reason = f"filter-{f.fallback_reason}" if f.fallback else None
        choice, brake = f.choice, False
        if f.fallback and self.config.fallback == "heuristic":
            from lrmpc.risk.heuristic import heuristic_risk

            terms = heuristic_risk(
                self.config.risk, r.position, r.radius, cands, guide_point, obs.humans, obs.obstacles
            )
            choice = int(np.argmin(terms.total))
        elif f.fallback and self.config.fallback == "brake":
            brake = True
        target = cands[choice]
        res = controller.solve(r.position, target, r.v_max, r.radius, obs.humans, obs.obstacles)
        velocity = np.zeros(2) if brake else np.asarray(res.velocity, float)
        if reason is None and res.fallback is not None:
            reason = f"mpc-{res.fallback}"
        expl = {"fallback_reason": reason} if reason is not None else {}
        if explain:
            expl.update(
                candidates=cands,
                risk=f.risk,
                mu=mu,
                var=var,
                jrd=f.jrd,
                cvar=f.cvar,
                rejected=~f.accepted,
                epistemic_rejected=~f.epistemic_ok,
                aleatoric_rejected=~f.aleatoric_ok,
                chosen=target.copy(),
                chosen_index=choice,
                filter_fallback=f.fallback_reason,
                predicted_trajectory=res.trajectory,
                guide_waypoint=guide_point,
                thresholds={"jrd": self.jrd_threshold, "cvar_eps": self.cvar_eps, "cvar": self.cvar_threshold},
                mpc_status=res.status,
                mpc_fallback=res.fallback,
                mpc_solve_ms=res.solve_ms,
            )
            if guide_path is not None:
                expl["global_path"] = guide_path
        return Action(velocity, fallback=reason is not None, explanation=expl)
