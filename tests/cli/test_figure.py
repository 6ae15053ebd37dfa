"""``lrmpc figure compare`` (the paper's Fig. 9) on a short scenario."""

from __future__ import annotations

import json

from PIL import Image

from lrmpc.cli.main import main
from lrmpc.sim.scenario import builtin_scenario


def test_compare_figure_for_two_methods(tmp_path, capsys):
    scenario = tmp_path / "short.json"
    scenario.write_text(
        json.dumps(builtin_scenario("obstacle-unaware").replace(name="short", time_limit=8.0).to_dict())
    )
    out = tmp_path / "fig"
    argv = [
        "figure",
        "compare",
        "--scenario",
        str(scenario),
        "--episode",
        "1",
        "--methods",
        "orca,sf",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    path = out / "compare_short_ep1.png"
    with Image.open(path) as im:
        assert im.format == "PNG"
        im.verify()
    printed = capsys.readouterr().out
    assert "orca:" in printed and "sf:" in printed


def test_compare_unknown_method_exits_2(tmp_path, capsys):
    assert main(["figure", "compare", "--methods", "orca,bogus", "--out", str(tmp_path / "fig")]) == 2
    assert "bogus" in capsys.readouterr().err
    assert not (tmp_path / "fig").exists()


def test_compare_bad_times_exits_2(tmp_path, capsys):
    assert main(["figure", "compare", "--times", "1,x", "--out", str(tmp_path / "fig")]) == 2
    assert "--times" in capsys.readouterr().err
