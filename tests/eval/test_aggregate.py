"""Aggregation follows the paper's equations (Sec. IV-D); the intervals are the documented ones."""

from __future__ import annotations

import json

import pytest

from lrmpc.eval.aggregate import BOOTSTRAP_RESAMPLES, bootstrap_ci, summarize, wilson_interval
from lrmpc.eval.metrics import ZONE_NAMES


def record(
    method="orca",
    scenario="free-aware",
    episode=0,
    outcome="success",
    time_s=30.0,
    path=25.0,
    n_humans=2,
    entered=(0, 0, 0, 0),
    zone_time=(0.0, 0.0, 0.0, 0.0),
    **extra,
) -> dict:
    rec = {
        "method": method,
        "scenario": scenario,
        "episode": episode,
        "seed": 0,
        "outcome": outcome,
        "collision_kind": "human" if outcome == "collision" else None,
        "time_s": time_s,
        "path_length_m": path,
        "n_humans": n_humans,
        "min_distance_m": 1.0,
        "min_ttc_s": None,
        "path_efficiency": None,
        "spl": 0.0,
        "collision_human": int(outcome == "collision"),
        "collision_obstacle": 0,
        "accel_mean_mps2": 0.5,
        "accel_max_mps2": 2.0,
        "jerk_mean_mps3": 1.0,
        "jerk_max_mps3": 4.0,
        "stalled_time_s": 0.0,
        "failure_to_progress": 0,
        "n_fallbacks": 0,
        "decision_ms_median": 1.0,
        "decision_ms_p95": 2.0,
        "decision_ms_max": 3.0,
    }
    for z, e, t in zip(ZONE_NAMES, entered, zone_time, strict=True):
        rec[f"zone_{z}_entered"], rec[f"zone_{z}_time"] = e, t
    rec.update(extra)
    return rec


def uneven_cell() -> list[dict]:
    """Three episodes with 2, 5 and 3 humans (10 in all) and one crashed episode."""
    return [
        record(
            episode=0,
            outcome="success",
            time_s=30.0,
            path=25.0,
            n_humans=2,
            entered=(1, 2, 2, 2),
            zone_time=(0.5, 0.75, 1.0, 1.5),
            path_efficiency=0.8,
            spl=0.8,
            min_ttc_s=2.0,
            decision_ms_median=1.0,
            decision_ms_p95=5.0,
            decision_ms_max=9.0,
        ),
        record(
            episode=1,
            outcome="collision",
            time_s=10.0,
            path=8.0,
            n_humans=5,
            entered=(3, 3, 4, 5),
            zone_time=(0.2, 0.4, 1.0, 2.0),
            min_ttc_s=0.0,
            decision_ms_median=2.0,
            decision_ms_p95=6.0,
            decision_ms_max=30.0,
        ),
        record(
            episode=2,
            outcome="timeout",
            time_s=200.0,
            path=40.0,
            n_humans=3,
            entered=(0, 0, 1, 3),
            zone_time=(0.0, 0.0, 0.25, 2.5),
            n_fallbacks=6,
            failure_to_progress=1,
            stalled_time_s=12.0,
            decision_ms_median=4.0,
            decision_ms_p95=7.0,
            decision_ms_max=10.0,
        ),
        {"method": "orca", "scenario": "free-aware", "episode": 3, "seed": 0, "outcome": "error", "error": "boom"},
    ]


def test_paper_equations_with_uneven_human_counts():
    records = uneven_cell() + [record(method="sf", episode=0, n_humans=4, entered=(4, 4, 4, 4))]
    rows = summarize(records)
    assert [(r["method"], r["scenario"]) for r in rows] == [("orca", "free-aware"), ("sf", "free-aware")]
    row = rows[0]
    counts = ("n_episodes", "n_ran", "n_errors", "n_success", "n_collision", "n_timeout")
    assert tuple(row[k] for k in counts) == (4, 3, 1, 1, 1, 1)
    # the crashed episode is a failure: every share is over all 4 episodes, and the shares add up to 1
    assert row["sr"] == pytest.approx(1 / 4)
    assert row["collision_rate"] == pytest.approx(1 / 4) and row["timeout_rate"] == pytest.approx(1 / 4)
    assert row["error_rate"] == pytest.approx(1 / 4)
    assert (row["error_rate_ci_low"], row["error_rate_ci_high"]) == pytest.approx(wilson_interval(1, 4))
    assert row["time_mean"] == pytest.approx((30 + 10 + 200) / 3)  # over ALL episodes that ran
    assert row["path_mean"] == pytest.approx((25 + 8 + 40) / 3)
    assert row["time_succ_mean"] == pytest.approx(30.0)  # over successful episodes
    assert row["path_succ_mean"] == pytest.approx(25.0)
    assert row["n_humans_total"] == 10
    # Zone Entry Ratio = sum of entered humans / sum of H_e (not the mean of per-episode ratios, 0.3667)
    assert row["zone_intimate_entry_ratio"] == pytest.approx((1 + 3 + 0) / 10)
    assert row["zone_personal_entry_ratio"] == pytest.approx((2 + 3 + 0) / 10)
    assert row["zone_social_entry_ratio"] == pytest.approx((2 + 4 + 1) / 10)
    assert row["zone_public_entry_ratio"] == pytest.approx((2 + 5 + 3) / 10)
    # Zone Time Ratio = sum over all humans of their time fractions / sum of H_e
    assert row["zone_intimate_time_ratio"] == pytest.approx((0.5 + 0.2 + 0.0) / 10)
    assert row["zone_personal_time_ratio"] == pytest.approx((0.75 + 0.4 + 0.0) / 10)
    assert row["zone_social_time_ratio"] == pytest.approx((1.0 + 1.0 + 0.25) / 10)
    assert row["zone_public_time_ratio"] == pytest.approx((1.5 + 2.0 + 2.5) / 10)
    # extra metrics: means over the episodes where they are defined
    assert row["path_efficiency_mean"] == pytest.approx(0.8) and row["path_efficiency_n"] == 1
    assert row["min_ttc_s_mean"] == pytest.approx(1.0) and row["min_ttc_s_n"] == 2
    assert row["spl_mean"] == pytest.approx(0.8 / 3)
    assert row["collision_human_mean"] == pytest.approx(1 / 3)
    assert row["n_fallbacks_mean"] == pytest.approx(2.0)
    assert row["failure_to_progress_mean"] == pytest.approx(1 / 3)
    assert row["stalled_time_s_mean"] == pytest.approx(4.0)
    assert (row["decision_ms_median"], row["decision_ms_p95"], row["decision_ms_max"]) == (2.0, 6.0, 30.0)
    assert rows[1]["zone_intimate_entry_ratio"] == pytest.approx(1.0)
    json.dumps(rows, allow_nan=False)


def test_no_success_gives_undefined_success_means():
    row = summarize([record(outcome="timeout"), record(episode=1, outcome="collision")])[0]
    assert row["sr"] == 0.0 and row["time_succ_mean"] is None and row["time_succ_mean_ci_low"] is None
    assert row["sr_ci_low"] == pytest.approx(0.0, abs=1e-12)


def test_rows_in_paper_order():
    recs = [record(method=m, scenario=s) for s in ("obstacle-unaware", "free-aware", "zzz") for m in ("sf", "orca")]
    keys = [(r["scenario"], r["method"]) for r in summarize(recs)]
    assert keys == [
        ("free-aware", "orca"),
        ("free-aware", "sf"),
        ("obstacle-unaware", "orca"),
        ("obstacle-unaware", "sf"),
        ("zzz", "orca"),
        ("zzz", "sf"),
    ]


def test_wilson_interval_known_values():
    # 0/10: upper bound z^2 / (n + z^2) = 3.8415 / 13.8415; 5/10: the tabulated (0.2366, 0.7634)
    low, high = wilson_interval(0, 10)
    assert low == pytest.approx(0.0, abs=1e-12) and high == pytest.approx(0.27753, abs=1e-5)
    low, high = wilson_interval(5, 10)
    assert (low, high) == (pytest.approx(0.23659, abs=1e-5), pytest.approx(0.76341, abs=1e-5))
    low, high = wilson_interval(72, 100)  # by hand: centre 0.71187, half-width 0.08675
    assert (low, high) == (pytest.approx(0.62512, abs=1e-4), pytest.approx(0.79860, abs=1e-4))
    assert wilson_interval(0, 0) == (None, None)


def test_bootstrap_ci_is_seeded_and_brackets_the_mean():
    values = [1.0, 2.0, 3.0, 10.0, 4.0, 5.0]
    low, high = bootstrap_ci(values)
    assert (low, high) == bootstrap_ci(values)  # deterministic
    assert low < sum(values) / len(values) < high
    assert min(values) <= low and high <= max(values)
    assert bootstrap_ci([3.0]) == (3.0, 3.0) and bootstrap_ci([]) == (None, None)
    assert BOOTSTRAP_RESAMPLES == 2000


def test_pop_ins_are_summed_over_a_cell_and_shown_in_its_report_column():
    """pop_ins 0, 2 and 1 over three episodes: the cell has 3; records without the field are left
    out (a cell of old records has none: undefined, shown as a dash)."""
    from lrmpc.eval.report import scenario_table

    rows = summarize([record(episode=k, pop_ins=n) for k, n in enumerate((0, 2, 1))] + [record(episode=3)])
    assert rows[0]["pop_ins"] == 3
    header, _, cells = scenario_table("free-aware", rows)[:3]
    titles = [t.strip() for t in header.strip("|").split("|")]
    assert [c.strip() for c in cells.strip("|").split("|")][titles.index("Pop-ins")] == "3"
    assert summarize([record()])[0]["pop_ins"] is None
