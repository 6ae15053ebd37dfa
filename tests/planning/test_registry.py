"""The planner registry: a new planner with a checkpoint is one spec and its module.

``ToyPlanner`` exists only here. Its "checkpoint" is a JSON file ``{"speed": m/s}``: it drives
straight at the goal at that speed, so a record's path length over its time is the checkpoint's
speed (a hand-computed reference for which file was used).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from lrmpc.cli.main import main
from lrmpc.eval.paper_values import paper_method_name
from lrmpc.eval.runner import CONFIG_FILE, EPISODES_FILE, read_records
from lrmpc.planning.base import Action, ConfiguredPlanner
from lrmpc.planning.registry import (
    PLANNERS,
    Artefact,
    PlannerSpec,
    UnknownMethodError,
    artefact_overrides,
    buildable_methods,
    listed_methods,
    make_planner,
    merged_options,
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

    slow_name = f"slow.json@sha256:{hashlib.sha256(slow.read_bytes()).hexdigest()}"  # no machine path
    for run, speed, checkpoint in (("default", 1.0, None), ("slow", 0.5, slow_name)):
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
        "orca", "sf", "attn-rnn", "hr-mpc", "mppi", "lr-mpc-paper", "lr-mpc", "toy", "oracle", "oracle-hr-mpc",
        "oracle-outcome",
    ]  # fmt: skip
    # what --help and the README list: the paper's five, the flagship, added baselines, one oracle
    assert listed_methods() == ["orca", "sf", "attn-rnn", "hr-mpc", "mppi", "lr-mpc-paper", "lr-mpc", "toy", "oracle"]
    assert privileged_methods() == ["oracle", "oracle-hr-mpc", "oracle-outcome"]
    assert paper_methods() == ["orca", "sf", "attn-rnn", "hr-mpc", "lr-mpc-paper"]  # the toy is not in the paper
    # lrmpc reproduce: the paper's methods and their variants (the flagship beside the paper's LR-MPC)
    assert reproduced_methods() == ["orca", "sf", "attn-rnn", "hr-mpc", "lr-mpc-paper", "lr-mpc"]
    # the flagship is spelt like the paper's LR-MPC but is not the paper's row
    assert paper_method_name("lr-mpc") is None and paper_method_name("lr_mpc_paper") == "LR-MPC"
    assert paper_method_name("LR-MPC") == "LR-MPC"
    assert artefact_overrides(["orca", "toy", "lr-mpc"], "checkpoint", "x.pt") == {
        "toy": {"checkpoint": "x.pt"},
        "lr-mpc": {"checkpoint": "x.pt"},
    }
    assert artefact_overrides(["attn-rnn"], "weights", "w.pt") == {"attn-rnn": {"weights": "w.pt"}}
    assert make_planner("toy").speed == 1.0
    assert toy.artefacts[0].default_path() == default_checkpoint()


def test_the_flagship_is_lr_mpc_defaults_and_the_paper_recipe_its_options():
    from lrmpc.planning.lr_mpc import LRMPCPlanner, shipped_checkpoint

    flagship, paper = make_planner("lr-mpc"), make_planner("lr-mpc-paper")
    # the class's defaults, with its NLP solves started from the straight line and the evasive step
    # as the MPC's last fallback
    mpc = {"warm_start": "straight", "fallback_chain": ("shifted", "evade"), "q_stage": 0.5}
    assert flagship.config == LRMPCPlanner.from_overrides(mpc=mpc).config
    assert flagship.config.checkpoint is None and flagship.config.fallback == "evade"
    assert paper.config == LRMPCPlanner.from_overrides(checkpoint="heuristic", fallback="heuristic").config
    assert paper.config.mpc.warm_start == make_planner("hr-mpc").config.mpc.warm_start == "shifted"
    assert "evade" not in paper.config.mpc.fallback_chain + make_planner("hr-mpc").config.mpc.fallback_chain
    assert paper.config.mpc.q_stage == make_planner("hr-mpc").config.mpc.q_stage == 0.0
    assert make_planner("lr-mpc-paper", filters="none").config.checkpoint == "heuristic"
    assert spec("lr-mpc").artefacts[0].default_path() == shipped_checkpoint("outcome")
    assert spec("lr-mpc-paper").artefacts[0].default_path() == shipped_checkpoint("heuristic")
    # the two PENNs really are the two shipped files
    assert flagship.risk_model.penn is not paper.risk_model.penn


def test_options_given_for_a_nested_config_keep_the_methods_own():
    assert merged_options({"mpc": {"warm_start": "straight"}, "a": 1}, {"mpc": {"q_goal_stage": 0.0}, "a": 2}) == {
        "mpc": {"warm_start": "straight", "q_goal_stage": 0.0},
        "a": 2,
    }
    flagship = make_planner("lr-mpc", mpc={"solver": "ipopt"}).config.mpc
    assert (flagship.solver, flagship.warm_start) == ("ipopt", "straight")
    assert make_planner("lr-mpc", mpc={"warm_start": "shifted"}).config.mpc.warm_start == "shifted"
    reproduced = method_config("lr-mpc", **spec("lr-mpc").paper_options)["mpc"]  # what lrmpc reproduce runs
    assert (reproduced["q_goal_stage"], reproduced["warm_start"]) == (0.0, "straight")
    assert make_planner("oracle-outcome").config.mpc == make_planner("lr-mpc").config.mpc
    assert make_planner("oracle").config.mpc == make_planner("lr-mpc").config.mpc


def test_a_retired_method_name_fails_naming_its_replacement():
    with pytest.raises(UnknownMethodError, match="renamed: use lr-mpc"):
        make_planner("lr-mpc-outcome")
    with pytest.raises(UnknownMethodError, match="renamed: use oracle .*oracle-hr-mpc"):
        make_planner("oracle-label")
    with pytest.raises(UnknownMethodError, match="unknown method 'nope'"):
        spec("nope")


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
    for name in ("hr-mpc", "lr-mpc-paper", "lr-mpc"):
        paper = method_config(name, **spec(name).paper_options)["mpc"]
        assert paper["q_stage"] == paper["q_goal_stage"] == 0.0
        default = method_config(name)["mpc"]
        assert default["q_goal_stage"] > 0 and {**default, "q_goal_stage": 0.0, "q_stage": 0.0} == paper


def test_a_planner_is_built_under_its_registry_name(toy, monkeypatch):
    """A variant (another method's class) is built under its own name, already inside ``__init__``."""
    seen = []
    real_init = ToyPlanner.__init__
    monkeypatch.setattr(
        ToyPlanner, "__init__", lambda self, config=None: (seen.append(self.name), real_init(self, config))[1]
    )
    monkeypatch.setitem(
        PLANNERS, "toy-variant", PlannerSpec("toy-variant", toy.factory, "Toy variant", variant_of="toy")
    )
    assert make_planner("toy").name == "toy" and make_planner("toy-variant").name == "toy-variant"
    assert seen == ["toy", "toy-variant"]
    assert ToyPlanner().name == "toy"  # built by hand: the class's name


def test_a_spec_is_privileged_exactly_when_its_planner_has_the_privileged_channel():
    """The flag lives on the spec only; the runner feeds a planner by its channel (observe_future /
    observe_outcomes), so the two must agree for every registered method."""
    import importlib

    for name, s in PLANNERS.items():
        module, attr = s.factory.split(":")
        cls = getattr(importlib.import_module(module), attr)
        channel = hasattr(cls, "observe_future") or hasattr(cls, "observe_outcomes")
        assert channel == s.privileged, name
        assert not hasattr(cls, "privileged"), name


@dataclass(frozen=True)
class StraightConfig:
    """``speed`` m/s straight at the goal."""

    speed: float = 0.8


class StraightPlanner(ConfiguredPlanner):
    """A user's planner defined outside lrmpc (here: in this test module)."""

    Config = StraightConfig
    name = "straight"

    def act(self, obs, *, explain=False):
        to_goal = np.asarray(obs.robot.goal, float) - np.asarray(obs.robot.position, float)
        dist = float(np.linalg.norm(to_goal))
        return Action(velocity=to_goal / dist * self.config.speed if dist > 1e-9 else np.zeros(2))


def _spawned_records(tasks):
    """``run_one`` of each task in a fresh ``spawn`` worker process (which imports only what the task
    names: the user's planner reaches it through the task, not through this process's registry)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from lrmpc.eval.runner import run_one

    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as pool:
        return list(pool.map(run_one, *zip(*tasks)))


def test_a_planner_registered_at_run_time_runs_in_a_spawned_worker(monkeypatch, empty_arena):
    from lrmpc.eval.runner import episode_tasks
    from lrmpc.planning.registry import shipped_spec
    from lrmpc.sim.scenario import load_scenario

    user = PlannerSpec("straight", f"{__name__}:StraightPlanner", "Straight", order=70)
    monkeypatch.setitem(PLANNERS, "straight", user)
    assert shipped_spec("straight") == user and shipped_spec("orca") is None
    scenario = load_scenario(empty_arena)
    tasks = episode_tasks(
        [("straight", scenario.name, 0)], {scenario.name: scenario}, 0, overrides={"straight": {"speed": 0.5}}
    )
    (rec,) = _spawned_records(tasks)
    assert rec["method"] == "straight" and rec["outcome"] == "success", rec.get("error")
    assert mean_speed(rec) == pytest.approx(0.5, rel=0.05)  # the override reached the worker too


def test_a_planner_named_by_module_path_runs_in_spawned_workers(tmp_path, empty_arena):
    """``--methods module:Class`` with two worker processes: no registration anywhere."""
    method = f"{__name__}:StraightPlanner"
    args = ["benchmark", "--methods", f"{method},orca", "--scenarios", str(empty_arena), "--episodes", "1"]
    assert main([*args, "--workers", "2", "--out", str(tmp_path / "run")]) == 0
    records, _ = read_records(tmp_path / "run" / EPISODES_FILE)
    (rec,) = [r for r in records if r["method"] == method]
    assert rec["outcome"] == "success" and mean_speed(rec) == pytest.approx(0.8, rel=0.05)


def test_installed_entry_points_become_specs_without_importing_them():
    from types import SimpleNamespace

    from lrmpc.planning.registry import entry_point_specs

    eps = [SimpleNamespace(name="mine", value="no_such_package.planners:Mine")]
    (s,) = entry_point_specs(eps)
    assert (s.name, s.factory) == ("mine", "no_such_package.planners:Mine")
