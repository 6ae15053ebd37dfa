"""``lrmpc plan``: prints length and time, writes path.json and path.png; clear errors."""

from __future__ import annotations

import json

import numpy as np

from lrmpc.cli.main import main


def test_plan_paper_scenario(tmp_path, capsys):
    out = tmp_path / "plan"
    assert main(["plan", "--scenario", "obstacle-aware", "--seed", "3", "--budget-ms", "2000", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "path" in text and " m " in text and " ms" in text
    record = json.loads((out / "path.json").read_text())
    assert {"path", "length_m", "plan_ms"} <= set(record)
    wp = np.array(record["path"])
    np.testing.assert_allclose(wp[[0, -1]], [[-8.0, -8.0], [8.0, 8.0]])
    assert record["length_m"] == np.linalg.norm(np.diff(wp, axis=0), axis=1).sum()
    assert record["found"] is True and record["plan_ms"] > 0
    assert f"{record['length_m']:.2f} m" in text
    png = (out / "path.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary files left behind
    # same seed, same path
    assert main(["plan", "--scenario", "obstacle-aware", "--seed", "3", "--out", str(tmp_path / "again")]) == 0
    assert json.loads((tmp_path / "again" / "path.json").read_text())["path"] == record["path"]


def test_plan_scenario_file_with_many_obstacles(tmp_path, capsys):
    scenario = {
        "name": "clutter",
        "obstacles": [{"center": [x, y], "radius": 0.6} for x in (-4.0, 0.0, 4.0) for y in (-4.0, 0.0, 4.0)],
    }
    path = tmp_path / "clutter.json"
    path.write_text(json.dumps(scenario))
    assert main(["plan", "--scenario", str(path), "--out", str(tmp_path / "o")]) == 0
    assert "clutter" in capsys.readouterr().out
    assert json.loads((tmp_path / "o" / "path.json").read_text())["found"] is True


def test_plan_start_inside_obstacle_is_a_clear_error(tmp_path, capsys):
    scenario = {"name": "blocked", "obstacles": [{"center": [-8.0, -8.0], "radius": 1.0}]}
    path = tmp_path / "blocked.json"
    path.write_text(json.dumps(scenario))
    assert main(["plan", "--scenario", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "robot.start" in err and "inside obstacles[0]" in err  # refused by the scenario check


def test_plan_no_path_in_budget_exits_1(tmp_path, capsys):
    wall = [{"center": [x, 0.0], "radius": 0.5} for x in np.arange(-10.0, 10.01, 0.8).tolist()]
    path = tmp_path / "wall.json"
    path.write_text(json.dumps({"name": "wall", "obstacles": wall}))
    assert main(["plan", "--scenario", str(path), "--budget-ms", "30", "--out", str(tmp_path / "o")]) == 1
    assert "no path" in capsys.readouterr().out
    record = json.loads((tmp_path / "o" / "path.json").read_text())
    assert record["found"] is False and (tmp_path / "o" / "path.png").exists()
