"""Data-driven defaults for the uncertainty filters' thresholds, from held-out *training-seed* data.

``lrmpc train-risk`` calls :func:`default_thresholds` on its validation split (whole episodes of the
training seeds, never seen by the optimiser; never the evaluation seed) and stores the result in the
checkpoint header as ``"thresholds"``; ``benchmarks/lr_mpc_thresholds.py`` then compares settings in
closed loop on another training seed and can rewrite them (:func:`set_thresholds`). Rules:

- ``cvar_eps`` (the tail level ``eps``): 0.1, a fixed choice (the worst 10% of each member's
  Gaussian), not fitted.
- ``jrd`` (``E_delta``): the ``jrd_quantile`` (99.5%) quantile of the Jensen-Renyi divergence over
  the validation candidates: a candidate is out of distribution when the ensemble disagrees more
  than on all but the most uncertain 0.5% of held-out in-distribution data. An absolute number,
  fixed at training time, never re-normalised per step (as the paper).
- ``cvar`` (``mu_bar``): the ``cvar_quantile`` (95%) quantile of the worst-case CVaR over the
  validation candidates whose label is *not* a collision, capped below the collision label: most
  safe candidates pass, a candidate predicted near the collision label (or with a heavy upper tail)
  does not.
"""

from __future__ import annotations

import numpy as np

DEFAULT_CVAR_EPS = 0.1
DEFAULT_JRD_QUANTILE = 99.5
DEFAULT_CVAR_QUANTILE = 95.0


def default_thresholds(
    predictor,
    features,
    labels,
    collision,
    *,
    collision_label: float | None = None,
    cvar_eps: float = DEFAULT_CVAR_EPS,
    jrd_quantile: float = DEFAULT_JRD_QUANTILE,
    cvar_quantile: float = DEFAULT_CVAR_QUANTILE,
) -> dict:
    """``{"jrd", "cvar_eps", "cvar", "rule", "stats"}`` from held-out ``features (S, D)``, ``labels (S,)``
    and the ``collision (S,)`` flags (module docstring); ``predictor.predict(features) -> mu, var``."""
    from lrmpc.risk.filters import jensen_renyi_divergence, worst_case_cvar

    x = np.asarray(features, np.float32)
    col = np.asarray(collision, bool)
    mu, var = [], []
    for i in range(0, len(x), 8192):
        m, v = predictor.predict(x[i : i + 8192])
        mu.append(m)
        var.append(v)
    mu, var = np.concatenate(mu, axis=1), np.concatenate(var, axis=1)
    jrd = jensen_renyi_divergence(mu, var)
    cvar = worst_case_cvar(mu, var, cvar_eps)
    e_delta = float(np.percentile(jrd, jrd_quantile))
    safe = cvar[~col] if (~col).any() else cvar
    mu_bar = float(np.percentile(safe, cvar_quantile))
    if collision_label is not None:
        mu_bar = min(mu_bar, 0.95 * float(collision_label))
    pred = mu.mean(axis=0)
    stats = {
        "n": int(len(x)),
        "jrd_p50_p99_max": [float(np.percentile(jrd, 50)), float(np.percentile(jrd, 99)), float(jrd.max())],
        "cvar_safe_p50_p95": [float(np.percentile(safe, 50)), float(np.percentile(safe, 95))],
        "pass_rate_safe": float(((jrd <= e_delta) & (cvar <= mu_bar))[~col].mean()) if (~col).any() else None,
        "pass_rate_collision": float(((jrd <= e_delta) & (cvar <= mu_bar))[col].mean()) if col.any() else None,
        "mae": float(np.abs(pred - np.asarray(labels, float)).mean()),
    }
    return {
        "jrd": e_delta,
        "cvar_eps": float(cvar_eps),
        "cvar": mu_bar,
        "rule": f"validation split: jrd = p{jrd_quantile:g} of JRD; cvar = p{cvar_quantile:g} of worst-case "
        f"CVaR_{cvar_eps:g} of non-colliding candidates (<= 0.95 collision label); see lrmpc.learning.thresholds",
        "stats": stats,
    }


def set_thresholds(path, jrd: float, cvar_eps: float, cvar: float, note: str) -> None:
    """Rewrite checkpoint ``path`` (atomically) with new ``"thresholds"`` in its header (weights unchanged);
    the previous values are kept under ``thresholds["previous"]``."""
    from lrmpc.learning.penn import load_checkpoint, save_checkpoint

    model, header = load_checkpoint(path)
    old = header.get("thresholds") or {}
    old.pop("previous", None)
    header["thresholds"] = {
        "jrd": float(jrd),
        "cvar_eps": float(cvar_eps),
        "cvar": float(cvar),
        "rule": note,
        "previous": old,
    }
    save_checkpoint(path, model, header, schema=header["feature_schema"])
