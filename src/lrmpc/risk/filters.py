"""Uncertainty-aware filtering of PENN risk predictions (paper Sec. III.D), one compiled pass over the candidates.

Inputs everywhere: the ensemble's per-member Gaussian predictions ``mu (E, M)`` and ``var (E, M)``
for ``M`` candidates (original target units, as :meth:`lrmpc.learning.penn.PENN.predict` gives).

Epistemic: Jensen-Renyi divergence (quadratic Renyi entropy) of the uniform mixture of the ``E``
member Gaussians, in closed form (Wang et al.)::

    JRD = -log( (1/E^2) sum_jk D_jk ) + (1/E) sum_j log D_jj
    D_jk = (var_j + var_k)^(-1/2) exp( -(mu_j - mu_k)^2 / (2 (var_j + var_k)) )

``D_jk`` is the Gaussian overlap integral ``int N_j N_k`` without its ``(2 pi)^(-1/2)`` factor,
which cancels between the two terms. We work with ``log D_jk`` in float64 and a log-sum-exp, so
very small variances do not underflow. Properties (tested): ``JRD <= log E`` always; ``JRD = 0``
for identical members; ``JRD >= 0`` when all members have the same variance. With *different*
variances it can be slightly negative (quadratic Renyi entropy is not concave: e.g. equal means
with variances 1 and 100 give -0.088); its exact lower bound is
``-2 (log mean_j D_jj^(1/2) - mean_j log D_jj^(1/2)) <= 0``. Negative values mean "no
disagreement" and pass any non-negative threshold. It measures mean spread *relative to sigma*,
which is why the PENN keeps a variance floor. A candidate is out of distribution when
``JRD > jrd_threshold`` (an absolute threshold, as the paper; never min-max normalised per step).

Aleatoric: the upper-tail CVaR at level ``eps`` of each member's Gaussian,
``CVaR_eps = mu + sigma * phi(Phi^-1(1 - eps)) / eps`` (the mean of the worst ``eps`` fraction),
and its worst case over the ensemble, the **maximum** over members (Eq. 8's sup). A candidate
passes when that worst case is ``<= cvar_threshold`` (the paper's ``mu_bar``).

Selection (:func:`filter_candidates`): among candidates passing both filters, the one with the
lowest mixture mean risk ``mean_j mu_j``. When none passes, a defined fallback, flagged with
``fallback=True`` and a reason: the candidate with the lowest worst-case CVaR among those that
passed the epistemic filter ("aleatoric": the model is confident but everything is risky), or, if
none passed that either, the lowest worst-case CVaR over all candidates ("epistemic": every
prediction is out of distribution). A planner may override the fallback (e.g. with the heuristic
choice or braking) using the flag; it should count fallbacks.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from statistics import NormalDist

import numba
import numpy as np


def _as_pair(mu, var) -> tuple[np.ndarray, np.ndarray]:
    mu = np.asarray(mu, np.float64)
    var = np.asarray(var, np.float64)
    if mu.ndim == 1:
        mu, var = mu[:, None], var[:, None]
    if mu.ndim != 2 or mu.shape != var.shape or mu.shape[0] < 1:
        raise ValueError(f"mu and var must both be (E, M), got {mu.shape} and {var.shape}")
    if np.any(~(var > 0)):
        raise ValueError("variances must be positive and finite")
    return mu, var


def jensen_renyi_divergence(mu, var) -> np.ndarray:
    """Epistemic uncertainty ``(M,)`` float64 of the ensemble Gaussians ``mu, var (E, M)`` (module docstring)."""
    return _scores(*_as_pair(mu, var), 0.0)[1]


@functools.lru_cache(maxsize=16)
def _tail_factor(eps: float) -> float:
    """``phi(Phi^-1(1 - eps)) / eps``: the upper-tail CVaR at level ``eps`` of N(0, 1)."""
    if not 0.0 < eps < 1.0:
        raise ValueError(f"CVaR tail level eps must be in (0, 1), got {eps}")
    z = NormalDist().inv_cdf(1.0 - eps)
    return math.exp(-0.5 * z * z) / math.sqrt(2.0 * math.pi) / eps


def cvar_gaussian(mu, var, eps: float) -> np.ndarray:
    """Upper-tail CVaR at level ``eps`` in (0, 1) of ``N(mu, var)``, elementwise (same shape)."""
    return np.asarray(mu, np.float64) + np.sqrt(np.asarray(var, np.float64)) * _tail_factor(eps)


def worst_case_cvar(mu, var, eps: float) -> np.ndarray:
    """Worst case over the ensemble ``(M,)``: the **maximum** over members of each member's CVaR."""
    return _scores(*_as_pair(mu, var), _tail_factor(eps))[2]


@numba.njit(cache=True)
def _scores(mu, var, k):
    """Per candidate of already checked float64 ``mu, var`` ``(E, M)``: the mixture mean
    ``mean_j mu_j``, the JRD (module docstring, ``log D_jk`` with a log-sum-exp) and the worst-case
    CVaR ``max_j mu_j + k sigma_j`` for the tail factor ``k`` (:func:`_tail_factor`); three ``(M,)``."""
    e, m = mu.shape
    risk, jrd, cvar = np.empty(m), np.empty(m), np.empty(m)
    log_d = np.empty(e * e)
    two_log_e = 2.0 * math.log(e)
    for c in range(m):
        peak, mean, self_term, worst = -np.inf, 0.0, 0.0, -np.inf
        for j in range(e):
            mean += mu[j, c]
            self_term += -0.5 * math.log(2.0 * var[j, c])
            worst = max(worst, mu[j, c] + math.sqrt(var[j, c]) * k)
            for i in range(e):
                s = var[j, c] + var[i, c]
                d = mu[j, c] - mu[i, c]
                log_d[j * e + i] = -0.5 * math.log(s) - 0.5 * d * d / s
                peak = max(peak, log_d[j * e + i])
        total = 0.0
        for i in range(e * e):
            total += math.exp(log_d[i] - peak)
        risk[c], cvar[c] = mean / e, worst
        jrd[c] = -(peak + math.log(total)) + two_log_e + self_term / e
    return risk, jrd, cvar


@dataclass(frozen=True)
class FilterResult:
    """Per-candidate scores and masks ``(M,)``, the chosen index and whether it is a fallback.

    ``risk``: mixture mean ``mean_j mu_j``; ``jrd``: epistemic score; ``cvar``: worst-case CVaR;
    ``epistemic_ok``/``aleatoric_ok``/``accepted`` bool masks; ``fallback_reason`` is
    ``None``, ``"aleatoric"`` or ``"epistemic"`` (module docstring).
    """

    risk: np.ndarray
    jrd: np.ndarray
    cvar: np.ndarray
    epistemic_ok: np.ndarray
    aleatoric_ok: np.ndarray
    accepted: np.ndarray
    choice: int
    fallback: bool
    fallback_reason: str | None


#: How :func:`filter_candidates` picks among the survivors: the lowest mixture mean (the paper) or
#: the lowest worst-case CVaR (risk-averse).
SELECTIONS = ("mean", "cvar")


def filter_candidates(
    mu,
    var,
    jrd_threshold: float | None,
    cvar_eps: float,
    cvar_threshold: float | None,
    select: str = "mean",
) -> FilterResult:
    """Epistemic filter, aleatoric filter, then the minimum mean risk (module docstring), or with
    ``select="cvar"`` the minimum worst-case CVaR among the survivors.

    ``mu, var`` ``(E, M)``; a threshold of ``None`` switches that filter off (ablations).
    """
    if select not in SELECTIONS:
        raise ValueError(f"select must be one of {SELECTIONS}, got {select!r}")
    mu, var = _as_pair(mu, var)
    m = mu.shape[1]
    if m == 0:
        raise ValueError("no candidates to filter")
    risk, jrd, cvar = _scores(mu, var, _tail_factor(float(cvar_eps)))
    ep_ok = np.ones(m, bool) if jrd_threshold is None else jrd <= jrd_threshold
    al_ok = np.ones(m, bool) if cvar_threshold is None else cvar <= cvar_threshold
    accepted = ep_ok & al_ok
    reason = None
    if accepted.any():
        choice = int(np.argmin(np.where(accepted, risk if select == "mean" else cvar, np.inf)))
    elif ep_ok.any():
        choice, reason = int(np.argmin(np.where(ep_ok, cvar, np.inf))), "aleatoric"
    else:
        choice, reason = int(np.argmin(cvar)), "epistemic"
    return FilterResult(
        risk=risk,
        jrd=jrd,
        cvar=cvar,
        epistemic_ok=ep_ok,
        aleatoric_ok=al_ok,
        accepted=accepted,
        choice=choice,
        fallback=reason is not None,
        fallback_reason=reason,
    )
