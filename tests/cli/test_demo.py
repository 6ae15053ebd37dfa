"""``lrmpc demo`` end to end on a short scenario."""

from __future__ import annotations

import json

import pytest
from PIL import Image

from lrmpc.cli.main import main
from lrmpc.sim.scenario import builtin_scenario


@pytest.fixture
def short_scenario(tmp_path):
    path = tmp_path / "short.json"
    path.write_text(json.dumps(builtin_scenario("free-aware").replace(name="short", time_limit=10.0).to_dict()))
    return path


def test_demo_writes_gif_png_and_metrics(tmp_path, short_scenario, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--scenario", str(short_scenario), "--out", str(out), "--max-frames", "30"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["episode.gif", "metrics.json", "trajectory.png"]
    with Image.open(out / "episode.gif") as im:
        assert im.format == "GIF" and im.n_frames > 1
    with Image.open(out / "trajectory.png") as im:
        assert im.format == "PNG"
        im.verify()
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) >= {"method", "scenario", "seed", "episode", "outcome", "time_s", "path_length_m"}
    assert metrics["outcome"] in ("success", "collision", "timeout")
    assert 0 < metrics["time_s"] <= 10.0 and metrics["path_length_m"] >= 0
    printed = capsys.readouterr().out
    assert metrics["outcome"] in printed and "path" in printed


def test_demo_names_a_variant_by_the_name_asked_for(tmp_path, short_scenario, capsys):
    out = tmp_path / "demo"
    argv = [
        "demo",
        "--method",
        "lr-mpc-paper",
        "--scenario",
        str(short_scenario),
        "--out",
        str(out),
        "--max-frames",
        "5",
    ]
    assert main(argv) == 0
    assert json.loads((out / "metrics.json").read_text())["method"] == "lr-mpc-paper"
    assert capsys.readouterr().out.startswith("lr-mpc-paper in short:")


@pytest.mark.parametrize("flag, bad", [("--method", "no-such-method"), ("--scenario", "no-such-scenario")])
def test_demo_bad_input_exits_2_naming_the_value(tmp_path, capsys, flag, bad):
    out = tmp_path / "demo"
    assert main(["demo", flag, bad, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert bad in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_demo_out_is_a_file_exits_2(tmp_path, short_scenario, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["demo", "--scenario", str(short_scenario), "--out", str(blocker / "sub")]) == 2
    assert "output directory" in capsys.readouterr().err
