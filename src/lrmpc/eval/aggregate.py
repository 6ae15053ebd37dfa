"""Aggregate per-episode records (:func:`lrmpc.eval.metrics.episode_record`) into one row per (method, scenario).

Definitions (paper Sec. IV-D, Table V). A cell's ``N_total = n_episodes`` counts *every* episode,
crashed ones (``outcome == "error"``, ``n_errors``) included: a crash is a failure, so a planner that
crashes on its hardest episodes does not look better for it. ``e`` runs over the
``N_ran = N_total - n_errors`` episodes that ran to an outcome (``n_ran``):

* ``sr = N_succ / N_total``; ``collision_rate = N_collision / N_total``; ``timeout_rate = N_timeout / N_total``;
  ``error_rate = n_errors / N_total`` (the four shares add up to 1); each with a 95% Wilson score
  interval (``*_ci_low``, ``*_ci_high``), see :func:`wilson_interval`.
* ``time_mean = (1/N_ran) sum_e T_e`` and ``path_mean = (1/N_ran) sum_e L_e`` over *all* episodes that ran;
  ``time_succ_mean`` / ``path_succ_mean`` the same over the ``N_succ`` successful episodes only
  (``None`` when there are none); each with a 95% percentile-bootstrap interval of the mean
  (:data:`BOOTSTRAP_RESAMPLES` resamples, seeded with :data:`BOOTSTRAP_SEED`), see :func:`bootstrap_ci`.
* ``zone_<z>_entry_ratio = sum_e zone_<z>_entered_e / sum_e H_e`` (Zone Entry Ratio) and
  ``zone_<z>_time_ratio = sum_e zone_<z>_time_e / sum_e H_e`` (Zone Time Ratio), with ``H_e`` the
  number of humans of episode ``e``: the denominator sums the humans of *all* episodes of the cell,
  the numerator sums over all humans of all episodes (``None`` when the cell has no humans at all).
* each metric ``m`` of :data:`lrmpc.eval.metrics.METRICS`, reduced as it declares over the episodes
  where it is defined (not ``None``): ``<m>_mean`` for a mean, ``<m>`` for a median, maximum or sum
  (``pop_ins``: the cell's total);
  ``<m>_n`` says how many episodes that was for an optional one (e.g. ``path_efficiency`` is defined on
  successful episodes only). ``collision_human`` / ``collision_obstacle`` / ``failure_to_progress``
  means are rates. ``decision_ms_median`` = median over episodes of the per-episode median;
  ``decision_ms_p95`` = median over episodes of the per-episode 95th percentile; ``decision_ms_max`` =
  the largest per-episode maximum. (Records keep per-episode summaries, not every step, so these are
  not percentiles of the pooled steps.)

A crashed episode has no time, path or zones: it is left out of every mean and ratio above.

Every aggregate is a function of the *set* of records: a cell's records are sorted by their key
(:data:`~lrmpc.eval.metrics.RECORD_KEY`) before anything is computed, so the bootstrap resamples the
same list whatever order ``episodes.jsonl`` holds them in (completion order depends on the worker
count, the backend and resuming).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from lrmpc.eval import metrics as _metrics
from lrmpc.eval.metrics import ZONE_NAMES
from lrmpc.planning.registry import method_order
from lrmpc.sim.scenario import SCENARIO_NAMES

#: Two-sided confidence level of every interval.
CONFIDENCE = 0.95
#: Number of bootstrap resamples of each mean.
BOOTSTRAP_RESAMPLES = 2000
#: Seed of the bootstrap generator (each interval draws from a fresh generator with this seed).
BOOTSTRAP_SEED = 0
#: Outcome of a record written for an episode that crashed.
ERROR_OUTCOME = "error"


def _z_value(confidence: float = CONFIDENCE) -> float:
    from statistics import NormalDist

    return NormalDist().inv_cdf(0.5 + confidence / 2.0)


def wilson_interval(successes: int, n: int, confidence: float = CONFIDENCE) -> tuple[float | None, float | None]:
    """Wilson score interval of a binomial proportion ``successes / n`` (``(None, None)`` when ``n == 0``).

    ``(p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)`` with ``z`` the normal quantile.
    """
    if n <= 0:
        return None, None
    z = _z_value(confidence)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def bootstrap_ci(
    values: Iterable[float],
    confidence: float = CONFIDENCE,
    n_resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[float | None, float | None]:
    """Percentile-bootstrap interval of the mean of ``values`` (``(None, None)`` if empty; the value itself if one)."""
    x = np.asarray(list(values), float)
    if len(x) == 0:
        return None, None
    if len(x) == 1 or np.all(x == x[0]):
        return float(x[0]), float(x[0])
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, len(x), size=(n_resamples, len(x)))].mean(axis=1)
    alpha = (1.0 - confidence) / 2.0
    low, high = np.quantile(means, [alpha, 1.0 - alpha])
    return float(low), float(high)


_REDUCE = {"mean": np.mean, "median": np.median, "max": np.max, "sum": np.sum}


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def _scenario_order(name: str) -> tuple[int, str]:
    return (SCENARIO_NAMES.index(name), "") if name in SCENARIO_NAMES else (len(SCENARIO_NAMES), name)


def group_records(records: Iterable[dict]) -> dict[tuple[str, str], list[dict]]:
    """Records grouped by (method, scenario), in report order: scenarios as
    :data:`~lrmpc.sim.scenario.SCENARIO_NAMES`, methods as the registry's ``order``
    (:func:`~lrmpc.planning.registry.method_order`), unknown names of either alphabetically after."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for rec in records:
        groups.setdefault((str(rec.get("method")), str(rec.get("scenario"))), []).append(rec)
    keys = sorted(groups, key=lambda k: (_scenario_order(k[1]), method_order(k[0])))
    return {k: groups[k] for k in keys}


def zone_ratio(records, zone: str, kind: str) -> float | None:
    """Zone Entry Ratio (``kind="entered"``) or Zone Time Ratio (``kind="time"``) of ``records``:
    ``sum_e zone_<zone>_<kind>_e / sum_e H_e`` (module docstring); ``None`` without humans."""
    humans = sum(int(r["n_humans"]) for r in records)
    return sum(float(r[f"zone_{zone}_{kind}"]) for r in records) / humans if humans else None


def _rate(row: dict, name: str, count: int, n: int) -> None:
    row[name] = count / n if n else None
    row[f"{name}_ci_low"], row[f"{name}_ci_high"] = wilson_interval(count, n)


def _mean_with_ci(row: dict, name: str, values: list[float]) -> None:
    row[name] = _mean(values)
    row[f"{name}_ci_low"], row[f"{name}_ci_high"] = bootstrap_ci(values)


def record_order(record: dict) -> tuple:
    """Sort key of a record: its :data:`~lrmpc.eval.metrics.RECORD_KEY`, the episode as a number."""
    episode = record.get("episode")
    number = episode if isinstance(episode, (int, float)) and not isinstance(episode, bool) else math.inf
    return (str(record.get("method")), str(record.get("scenario")), number, str(episode))


def summarize_cell(method: str, scenario: str, records: list[dict]) -> dict:
    """The summary row of one (method, scenario) cell (every field is defined in the module docstring)."""
    records = sorted(records, key=record_order)
    errors = [r for r in records if r.get("outcome") == ERROR_OUTCOME]
    eps = [r for r in records if r.get("outcome") != ERROR_OUTCOME]
    n = len(records)
    succ = [r for r in eps if r["outcome"] == "success"]
    row: dict = {
        "method": method,
        "scenario": scenario,
        "n_episodes": n,
        "n_ran": len(eps),
        "n_errors": len(errors),
        "n_success": len(succ),
        "n_collision": sum(r["outcome"] == "collision" for r in eps),
        "n_timeout": sum(r["outcome"] == "timeout" for r in eps),
    }
    _rate(row, "sr", row["n_success"], n)
    _rate(row, "collision_rate", row["n_collision"], n)
    _rate(row, "timeout_rate", row["n_timeout"], n)
    _rate(row, "error_rate", row["n_errors"], n)
    _mean_with_ci(row, "time_mean", [float(r["time_s"]) for r in eps])
    _mean_with_ci(row, "path_mean", [float(r["path_length_m"]) for r in eps])
    _mean_with_ci(row, "time_succ_mean", [float(r["time_s"]) for r in succ])
    _mean_with_ci(row, "path_succ_mean", [float(r["path_length_m"]) for r in succ])
    row["n_humans_total"] = sum(int(r["n_humans"]) for r in eps)
    for z in ZONE_NAMES:
        row[f"zone_{z}_entry_ratio"] = zone_ratio(eps, z, "entered")
        row[f"zone_{z}_time_ratio"] = zone_ratio(eps, z, "time")
    for m in _metrics.METRICS:
        values = [float(r[m.field]) for r in eps if r.get(m.field) is not None]
        row[m.summary_field] = float(_REDUCE[m.reduce](values)) if values else None
        if m.optional:
            row[f"{m.field}_n"] = len(values)
    return row


def summarize(records: list[dict]) -> list[dict]:
    """One summary row per (method, scenario), in report order; error records count as failures in the
    rates and are left out of the means (module docstring). Independent of the order of ``records``."""
    return [summarize_cell(method, scenario, recs) for (method, scenario), recs in group_records(records).items()]
