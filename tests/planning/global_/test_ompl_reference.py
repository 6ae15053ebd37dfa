"""Multi-RRT against OMPL's RRTConnect on the paper's map (the CI slice of
``benchmarks/multi_rrt_bench.py``, whose OMPL runner it reuses): both find valid paths whose length
is within 2 % of the exact optimum (tangents + arc around the inflated obstacle)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from lrmpc.planning.global_.base import World
from lrmpc.planning.global_.collision import CollisionChecker
from lrmpc.planning.global_.multi_rrt import MultiRRT
from lrmpc.planning.global_.reference import shortest_length_around_circle
from lrmpc.sim.scenario import builtin_scenario

pytest.importorskip("ompl", reason="the bench extra (pip install 'lrmpc[bench]'); make test installs it")

BENCH = Path(__file__).resolve().parents[3] / "benchmarks" / "multi_rrt_bench.py"
RUNS = 10


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("multi_rrt_bench", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def paper_map():
    scenario = builtin_scenario("obstacle-aware")
    world = World.from_scenario(scenario)
    start, goal = scenario.robot.start, scenario.robot.goal
    (center,), (radius,) = world.obstacles.centers, world.obstacles.radii
    optimum = shortest_length_around_circle(start, goal, center, radius + world.clearance)
    assert optimum > float(np.hypot(*np.subtract(goal, start)))  # the obstacle is in the way
    return world, start, goal, optimum


def test_multi_rrt_paths_are_valid_and_within_2_percent_of_the_optimum(paper_map):
    world, start, goal, optimum = paper_map
    checker = CollisionChecker(world, 0.0)
    for seed in range(RUNS):
        path = MultiRRT(seed=seed).plan_detailed(start, goal, world, 2.0).path
        assert path.found, seed
        assert checker.path_free(path.waypoints), seed
        np.testing.assert_allclose(path.waypoints[[0, -1]], [start, goal])
        assert optimum - 1e-9 <= path.length_m <= 1.02 * optimum, (seed, path.length_m / optimum)


def test_ompl_rrtconnect_after_simplification_is_valid_and_within_2_percent(bench, paper_map):
    world, start, goal, optimum = paper_map
    first_ms, raw, simplified, found, invalid = bench.run_ompl([(world, start, goal)], RUNS, "RRTConnect", 5.0)
    assert found == RUNS and invalid == 0
    assert np.all(np.asarray(simplified) >= optimum - 1e-6)  # nothing beats the exact optimum
    assert np.median(simplified) <= 1.02 * optimum
    assert np.median(simplified) < np.median(raw)  # simplification shortens RRTConnect's raw paths
