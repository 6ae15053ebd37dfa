"""``lrmpc demo --mp4 --mcap``: the optional outputs next to the GIF, PNG and metrics."""

from __future__ import annotations

import json

import pytest
from PIL import Image

from lrmpc.cli.main import main
from lrmpc.sim.scenario import builtin_scenario


def test_demo_mp4_and_mcap(tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    pytest.importorskip("mcap_ros2")
    imageio = pytest.importorskip("imageio.v2")
    scenario = tmp_path / "short.json"
    scenario.write_text(json.dumps(builtin_scenario("free-aware").replace(name="short", time_limit=3.0).to_dict()))
    out = tmp_path / "demo"
    args = ["demo", "--method", "orca", "--scenario", str(scenario), "--out", str(out), "--mp4", "--mcap"]
    assert main([*args, "--max-frames", "8", "--fps", "4"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["episode.gif", "episode.mcap", "episode.mp4", "metrics.json", "trajectory.png"]
    with Image.open(out / "episode.gif") as im, imageio.get_reader(out / "episode.mp4", format="FFMPEG") as video:
        assert video.get_meta_data()["size"] == im.size and max(im.size) >= 700
        assert video.count_frames() == 8 + 4


def test_demo_mp4_without_ffmpeg_plugin_exits_2_before_running(tmp_path, monkeypatch, capsys):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "imageio_ffmpeg" else real(name, *a)
    )
    out = tmp_path / "demo"
    assert main(["demo", "--method", "orca", "--out", str(out), "--mp4"]) == 2
    assert "lrmpc[video]" in capsys.readouterr().err and not out.exists()
