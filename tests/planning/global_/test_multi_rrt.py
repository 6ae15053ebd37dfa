"""Multi-RRT: valid paths on the paper's map and harder maps, determinism, budgets, errors."""

from __future__ import annotations

import numpy as np
import pytest
from rrt_maps import assert_path_valid, cluttered_world, paper_world, wall_world

from lrmpc.planning.global_.base import GlobalPlanner, World
from lrmpc.planning.global_.collision import CollisionChecker
from lrmpc.planning.global_.multi_rrt import MultiRRT, MultiRRTConfig, shortcut_path
from lrmpc.planning.global_.reference import shortest_length_around_circle
from lrmpc.sim.scenario import builtin_scenario
from lrmpc.sim.types import StaticObstacles

START, GOAL = np.array([-8.0, -8.0]), np.array([8.0, 8.0])


def test_is_a_global_planner():
    assert isinstance(MultiRRT(), GlobalPlanner)


@pytest.mark.parametrize("seed", range(5))
def test_paper_map_path_valid_and_near_optimal(seed):
    world = paper_world()
    path = MultiRRT(seed=seed).plan(START, GOAL, world, budget_s=2.0)
    assert path.found
    assert_path_valid(path.waypoints, START, GOAL, world)
    optimum = shortest_length_around_circle(START, GOAL, (0.0, 0.0), 1.0 + world.clearance)
    assert optimum - 1e-6 <= path.length_m <= 1.05 * optimum
    assert path.length_m == pytest.approx(np.linalg.norm(np.diff(path.waypoints, axis=0), axis=1).sum())


@pytest.mark.parametrize("map_seed", range(4))
def test_cluttered_maps_path_valid(map_seed):
    world = cluttered_world(map_seed)
    path = MultiRRT(seed=map_seed).plan(START, GOAL, world, budget_s=3.0)
    assert path.found
    assert_path_valid(path.waypoints, START, GOAL, world)


def test_narrow_passage_found():
    world = wall_world(gap_x=3.0, free_width=0.6)
    start, goal = np.array([-6.0, -8.0]), np.array([-6.0, 8.0])
    result = MultiRRT(seed=0).plan_detailed(start, goal, world, budget_s=5.0)
    assert result.path.found
    assert_path_valid(result.path.waypoints, start, goal, world)
    # it goes through the passage: it crosses y = 0 near x = 3
    wp = result.path.waypoints
    k = int(np.flatnonzero(np.sign(wp[:-1, 1]) != np.sign(wp[1:, 1]))[0])
    x_cross = wp[k, 0] + (wp[k + 1, 0] - wp[k, 0]) * (-wp[k, 1]) / (wp[k + 1, 1] - wp[k, 1])
    assert abs(x_cross - 3.0) < 0.3


def test_free_straight_line_is_returned_at_once():
    world = World.from_scenario(builtin_scenario("free-aware"))
    path = MultiRRT(seed=0).plan(START, GOAL, world, budget_s=1.0)
    assert path.found and len(path.waypoints) == 2
    assert path.length_m == pytest.approx(np.linalg.norm(GOAL - START))


def test_same_seed_same_path_and_seed_override():
    world = cluttered_world(1)
    a = MultiRRT(seed=7).plan(START, GOAL, world, budget_s=5.0)
    b = MultiRRT(seed=7).plan(START, GOAL, world, budget_s=5.0)
    np.testing.assert_array_equal(a.waypoints, b.waypoints)
    c = MultiRRT(seed=123).plan(START, GOAL, world, budget_s=5.0, seed=7)
    np.testing.assert_array_equal(a.waypoints, c.waypoints)
    ra = MultiRRT(seed=1).plan_detailed(START, GOAL, world, 5.0)
    rb = MultiRRT(seed=2).plan_detailed(START, GOAL, world, 5.0)
    assert not np.array_equal(ra.nodes, rb.nodes)


@pytest.fixture
def tick_clock(monkeypatch):
    """The planner's clock advances 1 ms at every reading (a machine of any speed): a time budget
    ends the search after a number of clock readings, never after a wall time."""
    import lrmpc.planning.global_.multi_rrt as mrt

    ticks = iter(range(10**9))
    monkeypatch.setattr(mrt.time, "perf_counter", lambda: 1e-3 * next(ticks))


def test_no_path_within_budget_is_a_result_not_an_exception(tick_clock):
    world = wall_world(closed=True)
    start, goal = np.array([-6.0, -8.0]), np.array([-6.0, 8.0])
    path = MultiRRT(seed=0).plan(start, goal, world, budget_s=0.05)
    assert not path.found
    assert 50.0 <= path.plan_ms < 1000.0  # the 50 ms budget of the injected clock ended it
    np.testing.assert_allclose(path.waypoints[0], start)
    assert CollisionChecker(world).path_free(path.waypoints)  # partial guidance is still collision-free


def test_budget_caps_a_hard_search(tick_clock):
    world = wall_world(free_width=0.05)  # a passage that is very unlikely to be found quickly
    cfg = MultiRRTConfig(max_iterations=10**9)
    res = MultiRRT(cfg, seed=0).plan_detailed((-6.0, -8.0), (-6.0, 8.0), world, budget_s=0.1)
    assert res.iterations < 10**5  # the budget stopped it (after about 100 clock readings), not the cap


@pytest.mark.parametrize(
    ("start", "goal", "match"),
    [
        ((0.0, 0.5), (8.0, 8.0), "start .* inside obstacle 0"),
        ((-8.0, -8.0), (1.2, 0.0), "goal .* inside obstacle 0 .* inflated"),  # in the margin only
        ((-11.0, 0.0), (8.0, 8.0), "start .* outside the world bounds"),
        ((-8.0, -8.0), (8.0, 10.5), "goal .* outside the world bounds"),
        ((np.nan, 0.0), (8.0, 8.0), "start .* not finite"),
    ],
)
def test_bad_start_or_goal_raises_naming_which(start, goal, match):
    with pytest.raises(ValueError, match=match):
        MultiRRT(seed=0).plan(start, goal, paper_world(), budget_s=0.1)


def test_bad_budget_and_config_raise():
    with pytest.raises(ValueError, match="budget_s"):
        MultiRRT().plan(START, GOAL, paper_world(), budget_s=0.0)
    with pytest.raises(ValueError, match="goal_bias"):
        MultiRRTConfig(goal_bias=1.5)
    with pytest.raises(ValueError, match="step_size"):
        MultiRRTConfig(step_size=-1.0)
    with pytest.raises(ValueError, match="replan_period"):
        MultiRRTConfig(replan_period=0)


def test_forest_is_consistent():
    world = wall_world()
    r = MultiRRT(seed=3).plan_detailed((-6.0, -8.0), (-6.0, 8.0), world, budget_s=5.0)
    checker = CollisionChecker(world)
    has_parent = r.parents >= 0
    # two roots only for the rooted trees; every edge collision-free; a child shares its parent's tree
    assert set(np.flatnonzero(~has_parent & (r.labels <= 1)).tolist()) == {0, 1}
    assert checker.segments_free(r.nodes[r.parents[has_parent]], r.nodes[has_parent]).all()
    assert np.array_equal(r.labels[has_parent], r.labels[r.parents[has_parent]])
    assert r.first_solution_ms is not None and r.first_solution_ms <= r.path.plan_ms
    assert (
        checker.path_free(r.raw_path) and r.path.length_m <= np.linalg.norm(np.diff(r.raw_path, axis=0), axis=1).sum()
    )


def test_segment_check_is_exact_for_circles():
    world = World((-5, -5, 5, 5), StaticObstacles(np.array([[0.0, 0.0]]), np.array([1.0])), 0.0)
    checker = CollisionChecker(world, margin=0.0)
    # a segment whose end points are far outside but whose middle cuts the circle
    assert not checker.segment_free((-3.0, 0.9), (3.0, 0.9))
    assert checker.segment_free((-3.0, 1.01), (3.0, 1.01))
    a = np.array([[-3.0, 0.9], [-3.0, 1.01], [0.0, 2.0]])
    b = np.array([[3.0, 0.9], [3.0, 1.01], [0.0, 4.0]])
    np.testing.assert_array_equal(checker.segments_free(a, b), [False, True, True])
    assert not checker.segment_free((0.0, 2.0), (0.0, 6.0))  # leaves the bounds


def test_shortcut_never_lengthens_and_stays_valid():
    world = cluttered_world(2)
    checker = CollisionChecker(world, 1e-3)
    raw = MultiRRT(seed=0).plan_detailed(START, GOAL, world, 5.0).raw_path
    out = shortcut_path(raw, checker, rounds=6)
    assert checker.path_free(out)
    assert np.linalg.norm(np.diff(out, axis=0), axis=1).sum() <= np.linalg.norm(np.diff(raw, axis=0), axis=1).sum()
    np.testing.assert_array_equal(out[0], raw[0])
    np.testing.assert_array_equal(out[-1], raw[-1])
