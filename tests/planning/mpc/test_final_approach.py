"""The final-approach stage cost (``MPCConfig.q_goal_stage``): on only when the target is the goal."""

import numpy as np
import pytest

pytest.importorskip("casadi")

from lrmpc.planning.hr_mpc import HRMPCPlanner  # noqa: E402
from lrmpc.planning.mpc import MPCConfig  # noqa: E402
from lrmpc.planning.mpc.controller import DCBFController  # noqa: E402
from lrmpc.sim.types import HumanArrays, Observation, RobotState, StaticObstacles  # noqa: E402

SMALL = dict(horizon=8, n_human_slots=6, n_obstacle_slots=1, dt=0.25)
R, DT = 0.3, 0.25


def random_humans(rng, n):
    pos = rng.uniform(-3, 3, (n, 2))
    pos = pos[np.linalg.norm(pos, axis=1) > 1.2]
    return HumanArrays(pos, rng.uniform(-1, 1, (len(pos), 2)), np.full(len(pos), 0.3), np.arange(len(pos)))


def drive(planner, goal, steps, tolerance=0.3):
    """Closed loop in an empty world from the origin: the speeds commanded until the robot is
    within ``tolerance`` m of ``goal`` (or ``steps`` decisions)."""
    pos, speeds = np.zeros(2), []
    for k in range(steps):
        robot = RobotState(pos, np.zeros(2), R, 1.0, goal)
        a = planner.act(Observation(k * DT, robot, HumanArrays.empty(), StaticObstacles(), DT, 5.0))
        pos = pos + DT * a.velocity
        speeds.append(float(np.linalg.norm(a.velocity)))
        if np.linalg.norm(pos - goal) <= tolerance:
            break
    return speeds


def planner(q_goal_stage):
    return HRMPCPlanner.from_overrides(
        mpc=dict(horizon=8, n_human_slots=2, n_obstacle_slots=1, q_goal_stage=q_goal_stage)
    )


def test_goal_within_reach_is_reached_sooner():
    # 3 m to go, done within 0.3 m: at v_max = 1 m/s and 0.25 s steps at least ceil(2.7 / 0.25) = 11 steps
    goal = np.array([3.0, 0.0])
    without, with_ = drive(planner(0.0), goal, 60), drive(planner(3.0), goal, 60)
    assert 11 <= len(with_) <= 13  # (almost) at v_max all the way: it stops at the goal, not at the horizon's end
    assert len(without) >= len(with_) + 6  # the terminal cost alone plans to arrive after the full 2 s horizon
    assert min(with_[:9]) > 0.99 and without[4] < 0.9  # the slow-down starts within 1 m, not at 3 m


def test_far_goal_plans_are_unchanged():
    # the goal 12 m away lies beyond the 5 m look-ahead: the target is a waypoint, not the goal
    goal = np.array([12.0, 1.0])
    a, b = drive(planner(0.0), goal, 6), drive(planner(3.0), goal, 6)
    np.testing.assert_allclose(a, b, atol=1e-9)


@pytest.mark.parametrize("solver", ["ipopt", "fatrop"])
def test_target_not_the_goal_gives_the_same_plan(solver):
    off = DCBFController(MPCConfig(solver=solver, **SMALL))
    on = DCBFController(MPCConfig(solver=solver, q_goal_stage=3.0, **SMALL))
    rng = np.random.default_rng(11)
    for _ in range(8):
        h, target = random_humans(rng, 6), rng.uniform(-5, 5, 2)
        off.reset(), on.reset()
        a = off.solve(np.zeros(2), target, 1.0, R, h, StaticObstacles())
        b = on.solve(np.zeros(2), target, 1.0, R, h, StaticObstacles(), final_approach=False)
        assert a.fallback == b.fallback
        np.testing.assert_allclose(a.controls, b.controls, atol=1e-6)


def test_fatrop_solves_the_final_approach_to_ipopt_optimum():
    ctl = {s: DCBFController(MPCConfig(solver=s, q_goal_stage=3.0, **SMALL)) for s in ("ipopt", "fatrop")}
    rng = np.random.default_rng(5)
    compared = 0
    for _ in range(12):
        h, target = random_humans(rng, 6), rng.uniform(-3, 3, 2)
        res = {}
        for s, c in ctl.items():
            c.reset()
            res[s] = c.solve(np.zeros(2), target, 1.0, R, h, StaticObstacles(), final_approach=True)
        if res["ipopt"].fallback is None and res["fatrop"].fallback is None:
            compared += 1
            a, b = res["ipopt"].cost, res["fatrop"].cost
            assert abs(a - b) <= 1e-3 * max(1.0, abs(a)), (a, b)
            np.testing.assert_allclose(res["fatrop"].controls, res["ipopt"].controls, atol=1e-2)
    assert compared >= 8


def test_the_stage_cost_is_in_the_optimum():
    # empty world, target 1 m ahead: with the cost the plan gets there sooner, and its cost exceeds the
    # terminal-only plan's by at least the stage term of the faster plan (all of it >= 0)
    c = DCBFController(MPCConfig(q_goal_stage=3.0, **SMALL))
    target, none = np.array([1.0, 0.0]), HumanArrays.empty()
    slow = c.solve(np.zeros(2), target, 1.0, R, none, StaticObstacles())
    c.reset()
    fast = c.solve(np.zeros(2), target, 1.0, R, none, StaticObstacles(), final_approach=True)
    d_slow = np.linalg.norm(slow.trajectory - target, axis=1)
    d_fast = np.linalg.norm(fast.trajectory - target, axis=1)
    assert np.all(d_fast[1:-1] < d_slow[1:-1]) and fast.velocity[0] > slow.velocity[0]
    stage = 3.0 * np.sum(d_fast[:-1] ** 2)  # q_goal sum_{t < N} ||x_t - target||^2 of the faster plan
    assert fast.cost - slow.cost >= stage - 1e-6


def test_negative_weight_is_refused():
    with pytest.raises(ValueError, match="q_goal_stage"):
        MPCConfig(q_goal_stage=-1.0)


def test_the_final_approach_is_a_target_at_the_goal_for_the_planner_and_the_outcome_labels():
    from lrmpc.planning.mpc.config import is_final_approach

    goal = np.array([3.0, -2.0])
    targets = np.array([[3.0, -2.0], [3.0 + 5e-7, -2.0], [3.0, -1.99], [0.0, 0.0]])
    assert is_final_approach(targets, goal).tolist() == [True, True, False, False]
    assert is_final_approach(goal, goal).shape == () and bool(is_final_approach(goal, goal))
