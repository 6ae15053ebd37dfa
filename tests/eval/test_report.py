"""Report files from a small synthetic ``episodes.jsonl`` (with a crashed episode and a truncated last line)."""

from __future__ import annotations

import csv
import json

import pytest

from lrmpc.cli.main import main
from lrmpc.eval.metrics import ZONE_NAMES
from lrmpc.eval.paper_values import PAPER_TABLE, paper_method_name, paper_row
from lrmpc.eval.report import ReportWarning, read_episodes, write_report


def rec(method, scenario, episode, outcome="success", time_s=30.0, path=25.0, n_humans=4, intimate=0) -> dict:
    r = {
        "method": method,
        "scenario": scenario,
        "episode": episode,
        "seed": 0,
        "outcome": outcome,
        "collision_kind": "human" if outcome == "collision" else None,
        "time_s": time_s,
        "path_length_m": path,
        "n_humans": n_humans,
        "min_distance_m": 0.8,
        "min_ttc_s": 3.0,
        "path_efficiency": 0.9 if outcome == "success" else None,
        "spl": 0.9 if outcome == "success" else 0.0,
        "collision_human": int(outcome == "collision"),
        "collision_obstacle": 0,
        "accel_mean_mps2": 0.3,
        "accel_max_mps2": 2.0,
        "jerk_mean_mps3": 1.0,
        "jerk_max_mps3": 8.0,
        "stalled_time_s": 0.5,
        "failure_to_progress": 0,
        "n_fallbacks": 0,
        "decision_ms_median": 0.2,
        "decision_ms_p95": 0.4,
        "decision_ms_max": 1.0,
    }
    for i, z in enumerate(ZONE_NAMES):
        r[f"zone_{z}_entered"] = intimate if i == 0 else n_humans
        r[f"zone_{z}_time"] = 0.1 * (i + 1) * n_humans / 4
    return r


@pytest.fixture
def run_dir(tmp_path):
    records = [
        rec("orca", "free-aware", 0, time_s=30.0, intimate=1),
        rec("orca", "free-aware", 1, outcome="collision", time_s=10.0, n_humans=6, intimate=2),
        rec("orca", "free-aware", 2, outcome="timeout", time_s=200.0),
        rec("sf", "free-aware", 0),
        rec("sf", "free-aware", 1),
        rec("orca", "obstacle-aware", 0),
        {
            "method": "sf",
            "scenario": "obstacle-aware",
            "episode": 0,
            "seed": 0,
            "outcome": "error",
            "error": "RuntimeError: solver exploded",
        },
    ]
    text = "".join(json.dumps(r) + "\n" for r in records) + '{"method": "orca", "scenario": "free-aw'
    (tmp_path / "episodes.jsonl").write_text(text)
    (tmp_path / "config.json").write_text(json.dumps({"seed": 0, "episodes": 3, "methods": ["orca", "sf"]}))
    return tmp_path


def test_report_files(run_dir):
    with pytest.warns(ReportWarning, match="truncated"):
        written = write_report(run_dir, paper=True)
    names = sorted(p.name for p in written)
    assert names == ["report.md", "summary.csv", "zones_free-aware.png", "zones_obstacle-aware.png"]
    assert not [p for p in run_dir.iterdir() if p.name.startswith(".")]  # no temporary files left behind
    for png in ("zones_free-aware.png", "zones_obstacle-aware.png"):
        assert (run_dir / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    rows = list(csv.DictReader((run_dir / "summary.csv").open()))
    assert [(r["scenario"], r["method"]) for r in rows] == [
        ("free-aware", "orca"),
        ("free-aware", "sf"),
        ("obstacle-aware", "orca"),
        ("obstacle-aware", "sf"),  # only a crash: a cell with SR 0, not a missing one
    ]
    crashed = rows[3]
    assert (crashed["n_episodes"], crashed["n_ran"], crashed["n_errors"]) == ("1", "0", "1")
    assert (float(crashed["sr"]), float(crashed["error_rate"]), crashed["time_mean"]) == (0.0, 1.0, "")
    orca = rows[0]
    assert (orca["n_episodes"], orca["n_errors"], orca["n_success"]) == ("3", "0", "1")
    assert float(orca["sr"]) == pytest.approx(1 / 3)
    assert float(orca["time_mean"]) == pytest.approx(80.0)
    assert float(orca["zone_intimate_entry_ratio"]) == pytest.approx(3 / 14)  # (1 + 2 + 0) / (4 + 6 + 4)
    assert orca["time_succ_mean"] == "30.0"

    md = (run_dir / "report.md").read_text()
    assert "## free-aware (paper Table I)" in md and "## obstacle-aware (paper Table II)" in md
    assert "| orca | 3 | 33.3 [" in md and "| 72.0 |" in md  # ours, then the paper's ORCA SR in Table I
    assert "LR-MPC (paper only)" in md
    assert "1 of them crashed: counted as failures in SR" in md and "solver exploded" in md
    assert "truncated last line" in md
    assert "zones_free-aware.png" in md and "- seed: `0`" in md

    with pytest.warns(ReportWarning):
        write_report(run_dir)  # without --paper: no paper columns
    assert "paper only" not in (run_dir / "report.md").read_text()


def test_invalid_line_in_the_middle_is_an_error(tmp_path):
    path = tmp_path / "episodes.jsonl"
    path.write_text(json.dumps(rec("orca", "free-aware", 0)) + "\n{oops\n" + json.dumps(rec("sf", "free-aware", 0)))
    with pytest.raises(ValueError, match=":2: invalid JSON"):
        read_episodes(path)


def test_duplicate_keys_kept_once_preferring_a_real_record(tmp_path):
    path = tmp_path / "episodes.jsonl"
    error = {"method": "orca", "scenario": "free-aware", "episode": 0, "outcome": "error"}
    lines = [rec("orca", "free-aware", 0, time_s=1.0), error, rec("orca", "free-aware", 1)]
    path.write_text("".join(json.dumps(r) + "\n" for r in lines))
    with pytest.warns(ReportWarning, match="duplicate"):
        records = read_episodes(path)
    assert [(r["episode"], r["outcome"]) for r in records] == [(0, "success"), (1, "success")]


def test_cli_report_and_errors(run_dir, tmp_path, capsys):
    assert main(["report", str(run_dir), "--paper"]) == 0
    out, err = capsys.readouterr()
    assert "report.md" in out and "warning: " in err
    assert main(["report", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "run directory not found" in err
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["report", str(empty)]) == 2
    assert "no episodes.jsonl" in capsys.readouterr().err


def test_paper_values_table():
    assert set(PAPER_TABLE) == {"free-aware", "obstacle-aware", "free-unaware", "obstacle-unaware"}
    assert paper_method_name("lr_mpc_paper") == "LR-MPC" and paper_method_name("attnrnn") == "AttnRNN"
    assert paper_method_name("lr-mpc") is None  # the flagship has no paper row
    assert paper_method_name("mine") is None
    assert paper_row("obstacle-unaware", "sf") == {
        "sr": 0.48,
        "time_mean": 42.19,
        "path_mean": 24.94,
        "time_succ_mean": 41.38,
        "path_succ_mean": 28.97,
    }
    assert paper_row("custom", "orca") is None
