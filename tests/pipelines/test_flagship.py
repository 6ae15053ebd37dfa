"""The flagship PENN's recipe: a miniature run trains an outcome-label checkpoint that the flagship
loads, from both a simulated and a recorded scene; bad recipes are one-line errors; ``lrmpc
reproduce --train-flagship`` gives the benchmark's ``lr-mpc`` this run's PENN."""

from __future__ import annotations

import pytest

from lrmpc.checks import ConfigError
from lrmpc.pipelines import reproduce as rp
from lrmpc.pipelines.flagship import FlagshipError, FlagshipRecipe, build_flagship


def _recorded_scene(tmp_path):
    rows = []
    for k in range(80):  # two walkers crossing the scene at 0.8 m/s, one frame per 0.4 s
        rows.append((10 * k, 1, 1.0 + 0.32 * k, 5.0))
        rows.append((10 * k, 2, 14.0, 0.5 + 0.2 * k))
    rec = tmp_path / "scene.txt"
    rec.write_text("".join(f"{f}\t{p}\t{x:.3f}\t{y:.3f}\n" for f, p, x, y in sorted(rows)))
    scene = tmp_path / "recorded.yaml"
    scene.write_text(f"name: recorded\ncrowd: {{model: replay, file: {rec}}}\n")
    return scene


def test_a_miniature_recipe_trains_an_outcome_checkpoint_the_flagship_loads(tmp_path, scenario_file):
    from lrmpc.learning.dataset import load_dataset
    from lrmpc.planning.registry import make_planner

    short = scenario_file("short", "time_limit: 20\n")
    recipe = FlagshipRecipe(
        seed=5,
        paper_scenarios=str(short),
        paper_episodes=1,
        rollouts=2,
        obstacle_worlds=(
            str(scenario_file("obstacles", "time_limit: 20\nobstacles: [{center: [0, 0], radius: 1.0}]\n")),
        ),
        recorded_scenes=(str(_recorded_scene(tmp_path)),),
        recorded_episodes=1,
        max_steps=3,
        max_epochs=2,
        patience=1,
    )
    out = tmp_path / "flagship" / "penn_outcome.pt"
    trained = build_flagship(out, recipe)
    assert trained.paths["checkpoint"] == out and out.is_file()
    header = trained.header
    assert header["data"]["label_kind"] == "outcome" and header["thresholds"]["jrd"] > 0
    assert header["thresholds"]["cvar_eps"] == recipe.cvar_eps == 0.3
    paper = load_dataset(out.parent / "outcome-paper.npz")
    recorded = load_dataset(out.parent / "outcome-recorded.npz")
    obstacles = load_dataset(out.parent / "outcome-obstacles.npz")
    # every candidate of every decision: 3 decisions x the candidates of one decision (81)
    assert len(paper) == len(recorded) == len(obstacles) == 3 * 81
    assert paper.meta["seeds"] == recorded.meta["seeds"] == obstacles.meta["seeds"] == [5]
    assert header["data"]["path"] == ["outcome-paper.npz", "outcome-obstacles.npz", "outcome-recorded.npz"]
    planner = make_planner("lr-mpc", checkpoint=str(out))
    planner.reset(seed=0)
    assert planner.risk_model.header["data"]["label_kind"] == "outcome"


def test_bad_recipes_are_one_line_errors(tmp_path):
    with pytest.raises(ConfigError, match="evaluation seed 0"):
        FlagshipRecipe(seed=0)
    with pytest.raises(ConfigError, match="paper_episodes must be an integer >= 1"):
        FlagshipRecipe(paper_episodes=0)
    with pytest.raises(ConfigError, match=r"FlagshipRecipe.cvar_eps must be in \(0, 1\), got 1.0"):
        FlagshipRecipe(cvar_eps=1.0)
    with pytest.raises(ConfigError, match="FlagshipRecipe.feature_version must be one of 4, 5, 6, got 3"):
        FlagshipRecipe(feature_version=3)
    with pytest.raises(FlagshipError, match="nope.yaml not found"):
        build_flagship(tmp_path / "x.pt", FlagshipRecipe(recorded_scenes=(str(tmp_path / "nope.yaml"),)))
    with pytest.raises(FlagshipError, match="obstacle world .*gone.yaml not found"):
        build_flagship(tmp_path / "x.pt", FlagshipRecipe(obstacle_worlds=(str(tmp_path / "gone.yaml"),)))
    assert not (tmp_path / "x.pt").exists()


def test_train_flagship_gives_lr_mpc_this_runs_penn(tmp_path):
    import shutil

    from lrmpc.planning.lr_mpc import shipped_checkpoint

    cfg = rp.ReproduceConfig(episodes=1, methods=("lr-mpc-paper", "lr-mpc"), train_flagship=True)
    names = [s.name for s in rp.active_stages(cfg)]
    assert names == ["collect", "train", "flagship", "benchmark", "report"]
    assert "flagship" not in [s.name for s in rp.active_stages(rp.ReproduceConfig())]
    for stage, name, variant in (("train", rp.CHECKPOINT, "heuristic"), ("flagship", "penn_outcome.pt", "outcome")):
        (tmp_path / stage).mkdir()
        shutil.copy(shipped_checkpoint(variant), tmp_path / stage / name)
    plan = rp._benchmark_plan(rp.Context(out=tmp_path, config=cfg))
    assert plan.method_overrides["lr-mpc"]["checkpoint"] == str((tmp_path / "flagship" / "penn_outcome.pt").resolve())
    assert plan.method_overrides["lr-mpc-paper"]["checkpoint"] == str((tmp_path / "train" / rp.CHECKPOINT).resolve())
