from lrmpc.cli.main import main
from lrmpc.sim import load_scenario


def test_scenario_list_and_roundtrip(tmp_path, capsys):
    assert main(["scenario"]) == 0
    assert "obstacle-unaware" in capsys.readouterr().out
    assert main(["scenario", "obstacle-aware"]) == 0
    path = tmp_path / "copy.yaml"
    path.write_text(capsys.readouterr().out)
    loaded = load_scenario(path)
    assert loaded.replace(name="obstacle-aware") == load_scenario("obstacle-aware")


def test_scenario_unknown_exits_2(capsys):
    assert main(["scenario", "mars"]) == 2
    assert "unknown scenario 'mars'" in capsys.readouterr().err
