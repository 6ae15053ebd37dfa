"""HR-MPC under faults: a non-finite observation gets the shifted previous plan; a time budget
reaches the solver."""

import dataclasses

import numpy as np
import pytest

pytest.importorskip("casadi")

from lrmpc.planning.guard import guard  # noqa: E402
from lrmpc.planning.hr_mpc import SOLVE_SHARE, HRMPCPlanner  # noqa: E402
from lrmpc.planning.mpc.solver import solver_options  # noqa: E402
from lrmpc.sim.types import HumanArrays, Observation, RobotState, StaticObstacles  # noqa: E402


def observation(human_x: float) -> Observation:
    robot = RobotState(np.zeros(2), np.zeros(2), 0.3, 1.0, np.array([8.0, 0.0]))
    humans = HumanArrays(np.array([[human_x, 1.5]]), np.array([[0.0, -0.5]]), np.array([0.3]), np.array([0]))
    return Observation(0.0, robot, humans, StaticObstacles(), 0.25, 5.0)


def test_nonfinite_observation_gets_the_shifted_previous_plan():
    planner = guard(HRMPCPlanner())
    planner.reset(seed=0)
    first = planner.act(observation(3.0), explain=True)
    assert not first.fallback
    plan = first.explanation["predicted_trajectory"]
    expected = (plan[2] - plan[1]) / 0.25  # the plan's second control
    bad = planner.act(observation(np.nan))
    assert bad.fallback and bad.explanation["fallback_reason"] == "nonfinite_observation"
    np.testing.assert_allclose(bad.velocity, expected, atol=1e-9)


def test_safe_action_brakes_without_a_plan():
    action = HRMPCPlanner().safe_action(observation(3.0))
    assert action.fallback and np.array_equal(action.velocity, [0.0, 0.0])


def test_decision_budget_becomes_the_ipopt_time_limit():
    planner = HRMPCPlanner(dataclasses.replace(HRMPCPlanner.Config(), mpc={"solver": "ipopt"}))
    planner.set_decision_budget(0.02)
    controller = planner._controller_for(0.25)
    assert controller.config.time_limit_s == pytest.approx(SOLVE_SHARE * 0.02)
    assert solver_options(controller.problem)["ipopt"]["max_wall_time"] == pytest.approx(SOLVE_SHARE * 0.02)
    assert np.all(np.isfinite(planner.act(observation(3.0)).velocity))
    planner.set_decision_budget(None)
    assert "max_wall_time" not in solver_options(planner._controller_for(0.25).problem)["ipopt"]
