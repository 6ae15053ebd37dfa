"""The planner registry: a new planner with a checkpoint is one spec and its module.

``ToyPlanner`` exists only here. Its "checkpoint" is a JSON file ``{"speed": m/s}``: it drives
straight at the goal at that speed, so a record's path length over its time is the checkpoint's
speed (a hand-computed reference for which file was used).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from lrmpc.cli.main import main
from lrmpc.eval.runner import CONFIG_FILE, EPISODES_FILE, read_records
from lrmpc.planning.base import Action, ConfiguredPlanner
from lrmpc.planning.registry import (
    PLANNERS,
    Artefact,
    PlannerSpec,
    artefact_overrides,
    buildable_methods,
    make_planner,
    method_config,
    method_names,
    paper_methods,
    privileged_methods,
    reproduced_methods,
    spec,
)

_DEFAULT: dict[str, Path] = {}


def default_checkpoint() -> Path:
    """The toy's "shipped" checkpoint (written by the ``toy`` fixture)."""
    return _DEFAULT["path"]


@dataclass(frozen=True)
class ToyConfig:
    """``checkpoint``: JSON file with the driving speed (m/s); None: :func:`default_checkpoint`."""

    checkpoint: str | None = None


class ToyPlanner(ConfiguredPlanner):
    Config = ToyConfig
    name = "toy"

    def __init__(self, config=None):
        super().__init__(config)
        path = Path(self.config.checkpoint) if self.config.checkpoint is not None else default_checkpoint()
        self.speed = float(json.loads(path.read_text())["speed"])

    def act(self, obs, *, explain=False):
        to_goal = np.asarray(obs.robot.goal, float) - np.asarray(obs.robot.position, float)
        dist = float(np.linalg.norm(to_goal))
        return Action(velocity=to_goal / dist * self.speed if dist > 1e-9 else np.zeros(2))


def _speed_file(path: Path, speed: float) -> Path:
    path.write_text(json.dumps({"speed": speed}))
    return path


@pytest.fixture
def toy(tmp_path, monkeypatch):
    """Register ``toy`` (in this process: the runs below use ``--workers 1``) with its checkpoint."""
    monkeypatch.setitem(_DEFAULT, "path", _speed_file(tmp_path / "shipped.json", 1.0))
    spec = PlannerSpec(
        "toy",
        f"{__name__}:ToyPlanner",
        "Toy",
        order=60,
        artefacts=(Artefact("checkpoint", "checkpoint", "toy speed file", default=f"{__name__}:default_checkpoint"),),
    )
    monkeypatch.setitem(PLANNERS, "toy", spec)
    return spec


@pytest.fixture
def empty_arena(scenario_file):
    return scenario_file("empty", "crowd:\n  n_humans: [0, 0]\ntime_limit: 60\n")


def mean_speed(record: dict) -> float:
    return record["path_length_m"] / record["time_s"]


def test_a_registered_toy_runs_in_the_benchmark_with_its_default_and_an_overridden_checkpoint(
    tmp_path, toy, empty_arena
):
    base = ["benchmark", "--methods", "toy,orca", "--scenarios", str(empty_arena), "--episodes", "1"]
    assert main([*base, "--workers", "1", "--out", str(tmp_path / "default")]) == 0
    slow = _speed_file(tmp_path / "slow.json", 0.5)
    assert main([*base, "--workers", "1", "--checkpoint", str(slow), "--out", str(tmp_path / "slow")]) == 0

    for run, speed, checkpoint in (("default", 1.0, None), ("slow", 0.5, str(slow))):
        config = json.loads((tmp_path / run / CONFIG_FILE).read_text())
        assert config["methods"]["toy"] == {"checkpoint": checkpoint}  # orca has no checkpoint: untouched
        assert "checkpoint" not in config["methods"]["orca"]
        records, _ = read_records(tmp_path / run / EPISODES_FILE)
        (rec,) = [r for r in records if r["method"] == "toy"]
        assert rec["outcome"] == "success"
        assert mean_speed(rec) == pytest.approx(speed, rel=0.05)
    rows = (tmp_path / "slow" / "summary.csv").read_text().splitlines()[1:]
    assert [r.split(",")[0] for r in rows if r] == ["orca", "toy"]  # the spec's order, not --methods'


def test_the_demo_takes_the_toy_checkpoint_and_a_flag_no_method_has_is_one_clear_error(
    tmp_path, toy, empty_arena, capsys
):
    slow = _speed_file(tmp_path / "slow.json", 0.5)
    out = tmp_path / "demo"
    args = ["demo", "--method", "toy", "--scenario", str(empty_arena), "--max-frames", "2", "--out", str(out)]
    assert main([*args, "--checkpoint", str(slow)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["path_length_m"] / metrics["time_s"] == pytest.approx(0.5, rel=0.05)

    bench = ["benchmark", "--methods", "orca", "--scenarios", str(empty_arena), "--episodes", "1"]
    assert main([*bench, "--checkpoint", str(slow), "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--checkpoint" in err[0] and "toy" in err[0] and "lr-mpc" in err[0]
    assert not (tmp_path / "bad").exists()


def test_a_method_that_cannot_be_built_here_is_left_out_of_the_buildable_ones_with_one_line(toy):
    assert "toy" in buildable_methods()
    default_checkpoint().unlink()  # its shipped model is missing
    lines = []
    methods = buildable_methods(warn=lines.append)
    assert "toy" not in methods and methods == [m for m in method_names() if m != "toy"]
    assert len(lines) == 1 and "toy" in lines[0] and "FileNotFoundError" in lines[0]


def test_specs_order_lists_and_paper_names(toy):
    assert method_names() == [
        "orca", "sf", "attn-rnn", "hr-mpc", "mppi", "lr-mpc", "lr-mpc-outcome", "toy", "oracle", "oracle-outcome",
        "oracle-label",
    ]  # fmt: skip
    assert privileged_methods() == ["oracle", "oracle-outcome", "oracle-label"]
    assert paper_methods() == ["orca", "sf", "attn-rnn", "hr-mpc", "lr-mpc"]  # the toy is not in the paper
    # lrmpc reproduce: the paper's methods and their variants
    assert reproduced_methods() == ["orca", "sf", "attn-rnn", "hr-mpc", "lr-mpc", "lr-mpc-outcome"]
    assert artefact_overrides(["orca", "toy", "lr-mpc"], "checkpoint", "x.pt") == {
        "toy": {"checkpoint": "x.pt"},
        "lr-mpc": {"checkpoint": "x.pt"},
    }
    assert artefact_overrides(["attn-rnn"], "weights", "w.pt") == {"attn-rnn": {"weights": "w.pt"}}
    assert make_planner("toy").speed == 1.0
    assert toy.artefacts[0].default_path() == default_checkpoint()


def test_a_variant_is_its_method_with_its_options():
    from lrmpc.planning.lr_mpc import shipped_checkpoint

    variant = make_planner("lr-mpc-outcome")
    assert variant.config.checkpoint == "outcome"
    assert variant.config == make_planner("lr-mpc", checkpoint="outcome", fallback="evade").config
    assert make_planner("lr-mpc-outcome", filters="none").config.checkpoint == "outcome"
    assert method_config("lr-mpc-outcome")["checkpoint"] == "outcome"
    assert spec("lr-mpc-outcome").artefacts[0].default_path() == shipped_checkpoint("outcome")


def test_every_paper_set_up_is_a_valid_config_of_its_method():
    for s in PLANNERS.values():
        if s.paper_options:
            config = method_config(s.name, **s.paper_options)
            for option, value in s.paper_options.items():
                if isinstance(value, dict):  # a nested config: the fields given, the others at their defaults
                    assert {k: config[option][k] for k in value} == value
                else:
                    assert config[option] == value


def test_the_paper_mpc_cost_is_eq_a():
    # eq. (a): terminal cost and control effort only; the final-approach stage cost is this library's
    for name in ("hr-mpc", "lr-mpc", "lr-mpc-outcome"):
        paper = method_config(name, **spec(name).paper_options)["mpc"]
        assert paper["q_stage"] == paper["q_goal_stage"] == 0.0
        default = method_config(name)["mpc"]
        assert default["q_goal_stage"] > 0 and {**default, "q_goal_stage": 0.0} == paper
