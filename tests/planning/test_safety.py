"""The static-obstacle safety filter: its QP against a general solver (scipy SLSQP), and the
barrier condition along a closed loop in the simulator with a policy that drives straight at an
obstacle."""

from __future__ import annotations

import numpy as np
import pytest

from lrmpc.eval.episode import run_episode
from lrmpc.planning.base import Action
from lrmpc.planning.safety import barrier_halfplanes, closest_feasible, filter_static
from lrmpc.sim.scenario import CrowdConfig, ObstacleConfig, RobotConfig, ScenarioConfig
from lrmpc.sim.types import HumanArrays, Observation, RobotState, StaticObstacles


def test_closest_feasible_matches_slsqp_on_random_halfplanes(slsqp_projection):
    rng = np.random.default_rng(4)
    for _ in range(60):
        k = int(rng.integers(1, 5))
        A = rng.normal(size=(k, 2))
        b = rng.uniform(0.0, 1.0, size=k)  # the origin is feasible, as outside the obstacles
        v_ref = rng.normal(scale=2.0, size=2)
        v = closest_feasible(v_ref, A, b)
        assert np.all(A @ v <= b + 1e-9)
        np.testing.assert_allclose(v, slsqp_projection(v_ref, A, b), atol=1e-5)


def _obs(position, velocity=(0.0, 0.0), dt=0.25):
    robot = RobotState(np.asarray(position, float), np.asarray(velocity, float), 0.3, 1.0, np.array([10.0, 0.0]))
    obstacles = StaticObstacles(np.array([[0.0, 0.0]]), np.array([1.0]))
    return Observation(0.0, robot, HumanArrays.empty(), obstacles, dt, 5.0)


def test_a_command_away_from_the_obstacles_is_kept_and_one_into_it_is_slowed_to_the_barrier():
    obs = _obs((-2.0, 0.0))  # h = 2 - 1 - 0.3 - 0.05 = 0.65 m
    v, changed = filter_static(np.array([-1.0, 0.0]), obs, gamma=0.5, margin=0.05)
    assert not changed and np.array_equal(v, [-1.0, 0.0])
    v, changed = filter_static(np.array([1.0, 0.0]), obs, gamma=0.5, margin=0.05)
    # straight at the centre: the condition v dt <= gamma h gives v_x = 0.5 * 0.65 / 0.25 = 1.3 > 1: kept
    assert not changed
    obs = _obs((-1.6, 0.0))  # h = 0.25 m: v_x <= 0.5 m/s
    v, changed = filter_static(np.array([1.0, 0.3]), obs, gamma=0.5, margin=0.05)
    assert changed
    np.testing.assert_allclose(v, [0.5, 0.3], atol=1e-12)  # the tangential part is kept
    A, b = barrier_halfplanes(obs, 0.5, 0.05)
    np.testing.assert_allclose(A, [[0.25, 0.0]])
    np.testing.assert_allclose(b, [0.125])


class _StraightAtTheGoal:
    """A policy that never looks at obstacles: full speed towards the goal, made safe by the filter."""

    name = "straight"

    def __init__(self, gamma):
        self.gamma = gamma

    def reset(self, *, seed=None):
        pass

    def act(self, obs, *, explain=False):
        d = obs.robot.goal - obs.robot.position
        v = d / max(np.linalg.norm(d), 1e-9) * obs.robot.v_max
        return Action(velocity=filter_static(v, obs, self.gamma, 0.05)[0], explanation={})


@pytest.mark.parametrize("gamma", [0.2, 1.0])
def test_the_filter_keeps_the_barrier_condition_in_closed_loop(gamma):
    scenario = ScenarioConfig(
        name="wall-ahead",
        robot=RobotConfig(start=(-6.0, 0.05), goal=(6.0, 0.0)),
        obstacles=(ObstacleConfig(center=(0.0, 0.0), radius=1.5),),
        crowd=CrowdConfig(n_humans=(0, 0)),
        time_limit=30.0,
    )
    trace = run_episode(_StraightAtTheGoal(gamma), scenario, seed=1, episode=0)
    assert trace.outcome != "collision"
    h = np.linalg.norm(trace.robot_positions, axis=1) - (1.5 + 0.3 + 0.05)
    assert h.min() > 0
    # the exact barrier condition h(k+1) >= (1 - gamma) h(k) of the executed steps
    assert np.all(h[1:] >= (1 - gamma) * h[:-1] - 1e-9)
