"""Paired comparison of two methods on the same episodes (``lrmpc compare``).

Two benchmark runs (or one run holding both methods) are matched episode by episode on
``(scenario, seed, episode)``: the simulator is deterministic given those, so both methods met the
same crowd. Per scenario (``n`` = matched episodes; a crashed ``error`` episode is a failure, as in
:mod:`lrmpc.eval.aggregate`, so a method that crashes on the hard episodes does not look better):

* ``sr_a``, ``sr_b``: success rates; ``only_a`` / ``only_b``: episodes only A / only B solved;
  ``errors_a`` / ``errors_b``: crashed episodes;
  ``mcnemar_p``: the exact two-sided McNemar test of that discordance (:func:`mcnemar_exact`: a
  binomial test of ``only_a`` out of ``only_a + only_b`` at 1/2). With paired episodes this is far
  more sensitive than comparing two Wilson intervals.
* ``intimate_a`` / ``personal_a`` (and ``_b``): zone entry ratios over all matched episodes that ran, as in
  :func:`lrmpc.eval.aggregate.zone_ratio` (entered humans / humans);
* the same over the episodes *both* solved (``*_both``) and ``time_both_a`` / ``_b``: the mean time
  to goal there. A method that collides early stops meeting humans, which lowers its entry ratio
  over all episodes; on the episodes both solved the two robots crossed the whole crowd.
  ``efficiency_both_a`` / ``_b``: the mean path efficiency there.
* per episode that ran: ``stalls_a`` / ``_b`` the mean stall recoveries, ``fallbacks_mpc_a`` /
  ``_b`` and ``fallbacks_filter_a`` / ``_b`` the mean fallbacks by reason (None where the records
  do not carry the field); ``decision_ms_a`` / ``_b`` the median over episodes of their median
  decision time.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Iterable

from lrmpc.eval.aggregate import ERROR_OUTCOME, zone_ratio

ZONES = ("intimate", "personal")


class CompareError(ValueError):
    """Records that cannot be paired (one line)."""


def mcnemar_exact(only_a: int, only_b: int) -> float:
    """Exact two-sided McNemar p-value for ``only_a`` / ``only_b`` discordant pairs (1 when there are none)."""
    n = only_a + only_b
    if n == 0:
        return 1.0
    k = min(only_a, only_b)
    return min(1.0, 2.0 * sum(math.comb(n, i) for i in range(k + 1)) / 2.0**n)


def _by_key(records: Iterable[dict], method: str) -> dict[tuple, dict]:
    return {(r["scenario"], r["seed"], r["episode"]): r for r in records if r.get("method") == method}


def _ran(records: list[dict]) -> list[dict]:
    return [r for r in records if r.get("outcome") != ERROR_OUTCOME]


def _mean(records: list[dict], field: str) -> float | None:
    """Mean of ``field`` over the records that carry it (None counts as 0 where other records have
    the field: a planner without stall recoveries has none), None when no record has it."""
    values = [r.get(field) for r in records]
    if not records or all(v is None for v in values):
        return None
    return sum(v or 0 for v in values) / len(values)


def paired_rows(records_a: Iterable[dict], method_a: str, records_b: Iterable[dict], method_b: str) -> list[dict]:
    """One row per scenario (in the order first met in A) with the fields of the module docstring."""
    a, b = _by_key(records_a, method_a), _by_key(records_b, method_b)
    if not a:
        raise CompareError(f"no episodes of method {method_a!r} in the first run")
    if not b:
        raise CompareError(f"no episodes of method {method_b!r} in the second run")
    keys = [k for k in a if k in b]
    if not keys:
        raise CompareError(
            f"{method_a} and {method_b} share no (scenario, seed, episode): were the runs made with the same --seed?"
        )
    rows = []
    for scenario in dict.fromkeys(k[0] for k in keys):
        ks = [k for k in keys if k[0] == scenario]
        ra, rb = [a[k] for k in ks], [b[k] for k in ks]
        sa = [r["outcome"] == "success" for r in ra]
        sb = [r["outcome"] == "success" for r in rb]
        only_a = sum(x and not y for x, y in zip(sa, sb))
        only_b = sum(y and not x for x, y in zip(sa, sb))
        both = [i for i, (x, y) in enumerate(zip(sa, sb)) if x and y]
        row = {
            "scenario": scenario,
            "n": len(ks),
            "sr_a": sum(sa) / len(ks),
            "sr_b": sum(sb) / len(ks),
            "only_a": only_a,
            "only_b": only_b,
            "mcnemar_p": mcnemar_exact(only_a, only_b),
            "errors_a": sum(r.get("outcome") == ERROR_OUTCOME for r in ra),
            "errors_b": sum(r.get("outcome") == ERROR_OUTCOME for r in rb),
            "n_both": len(both),
        }
        for z in ZONES:
            row[f"{z}_a"], row[f"{z}_b"] = zone_ratio(_ran(ra), z, "entered"), zone_ratio(_ran(rb), z, "entered")
            row[f"{z}_both_a"] = zone_ratio([ra[i] for i in both], z, "entered")
            row[f"{z}_both_b"] = zone_ratio([rb[i] for i in both], z, "entered")
        row["time_both_a"] = sum(ra[i]["time_s"] for i in both) / len(both) if both else None
        row["time_both_b"] = sum(rb[i]["time_s"] for i in both) / len(both) if both else None
        for side, recs in (("a", ra), ("b", rb)):
            ran = _ran(recs)
            row[f"efficiency_both_{side}"] = _mean([recs[i] for i in both], "path_efficiency")
            row[f"stalls_{side}"] = _mean(ran, "stall_recoveries")
            row[f"fallbacks_mpc_{side}"] = _mean(ran, "n_fallbacks_mpc")
            row[f"fallbacks_filter_{side}"] = _mean(ran, "n_fallbacks_filter")
            ms = [r["decision_ms_median"] for r in ran if r.get("decision_ms_median") is not None]
            row[f"decision_ms_{side}"] = statistics.median(ms) if ms else None
        rows.append(row)
    return rows


def format_rows(rows: list[dict], name_a: str, name_b: str) -> str:
    """A markdown table of :func:`paired_rows` (SR in %, ratios to 3 decimals)."""

    def f(v, spec="{:.3f}"):
        return "-" if v is None else spec.format(v)

    def crashed(r):
        return f" ({r['errors_a']} / {r['errors_b']} crashed)" if r["errors_a"] or r["errors_b"] else ""

    head = (
        f"A = {name_a}, B = {name_b}; paired on (scenario, seed, episode)\n\n"
        "| scenario | n | SR A / B % | only A / only B | McNemar p | intimate A / B | personal A / B "
        "| both solved | intimate A / B (both) | personal A / B (both) | T A / B s (both) |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|"
    )
    lines = [head]
    for r in rows:
        lines.append(
            f"| {r['scenario']} | {r['n']}{crashed(r)} | {100 * r['sr_a']:.0f} / {100 * r['sr_b']:.0f} | "
            f"{r['only_a']} / {r['only_b']} | {r['mcnemar_p']:.3f} | {f(r['intimate_a'])} / {f(r['intimate_b'])} | "
            f"{f(r['personal_a'])} / {f(r['personal_b'])} | {r['n_both']} | "
            f"{f(r['intimate_both_a'])} / {f(r['intimate_both_b'])} | "
            f"{f(r['personal_both_a'])} / {f(r['personal_both_b'])} | "
            f"{f(r['time_both_a'], '{:.1f}')} / {f(r['time_both_b'], '{:.1f}')} |"
        )
    lines += [
        "",
        "| scenario | path eff. A / B (both) | stall recoveries / ep. A / B | MPC fallbacks / ep. A / B "
        "| filter fallbacks / ep. A / B | decision ms (median) A / B |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        cells = [
            f"{f(r['efficiency_both_a'])} / {f(r['efficiency_both_b'])}",
            *(
                f"{f(r[k + '_a'], '{:.2f}')} / {f(r[k + '_b'], '{:.2f}')}"
                for k in ("stalls", "fallbacks_mpc", "fallbacks_filter", "decision_ms")
            ),
        ]
        lines.append(f"| {r['scenario']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
