"""Every config checks its own values where it is defined: the same refusal from Python, ``--set`` and
a scenario file (one line, exit 2 at the CLI)."""

from __future__ import annotations

import pytest

from lrmpc.checks import ConfigError
from lrmpc.cli.main import main
from lrmpc.planning.orca import OrcaPlannerConfig
from lrmpc.planning.social_force import SocialForcePlannerConfig
from lrmpc.risk.heuristic import HeuristicRiskConfig
from lrmpc.sim.env import RewardConfig
from lrmpc.sim.humans.orca_crowd import OrcaCrowdConfig
from lrmpc.sim.humans.social_force import SocialForceConfig


@pytest.mark.parametrize(
    "cls, field, bad",
    [
        (OrcaPlannerConfig, "time_horizon", -1.0),
        (OrcaPlannerConfig, "neighbor_dist", 0.0),
        (OrcaPlannerConfig, "max_neighbors", 0),
        (OrcaCrowdConfig, "time_horizon_obst", 0.0),
        (OrcaCrowdConfig, "robot_margin", -0.1),
        (SocialForceConfig, "B", 0.0),
        (SocialForceConfig, "lam", 1.5),
        (SocialForcePlannerConfig, "noise", -0.02),
        (HeuristicRiskConfig, "eps", 0.0),
        (HeuristicRiskConfig, "n_samples", 0),
        (RewardConfig, "discomfort_dist", -1.0),
        (RewardConfig, "success_reward", float("nan")),
    ],
)
def test_a_bad_value_is_refused_naming_the_config_and_field(cls, field, bad):
    cls()  # the defaults pass
    with pytest.raises(ConfigError, match=rf"^{cls.__name__}\.{field} must be ") as info:
        cls(**{field: bad})
    assert info.value.field == field


def test_set_refuses_a_bad_planner_option_in_one_line(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["benchmark", "--methods", "orca", "--set", "orca.time_horizon=-1", "--episodes", "1", "--workers", "1"]
    assert main([*args, "--scenarios", "free-aware", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith("orca.time_horizon must be > 0, got -1.0") and "\n" not in err
    assert not out.exists()  # nothing half-written


def test_a_scenario_file_refuses_a_bad_crowd_option_by_its_path(tmp_path, capsys):
    scenario = tmp_path / "bad.yaml"
    scenario.write_text("crowd:\n  model: orca\n  orca:\n    time_horizon: -1\n")
    assert main(["scenario", str(scenario)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith("crowd.orca.time_horizon must be > 0, got -1.0") and "\n" not in err


def test_a_one_row_recording_is_refused_naming_the_recording(tmp_path, capsys):
    recording = tmp_path / "one.txt"
    recording.write_text("0 1 1.0 2.0\n")
    scenario = tmp_path / "replay.yaml"
    scenario.write_text(f"crowd:\n  model: replay\n  file: {recording}\n")
    assert main(["scenario", str(scenario)]) == 2
    err = capsys.readouterr().err.strip()
    assert str(recording) in err and "two frames" in err and "arena_size" not in err
