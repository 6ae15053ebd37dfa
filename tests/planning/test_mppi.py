"""``mppi``: behaviour in small worlds and the MPPI update checked by hand."""

import math

import numpy as np
import pytest

from lrmpc.eval.episode import run_episode
from lrmpc.planning import Planner, make_planner
from lrmpc.planning.mppi import MPPIConfig, MPPIPlanner, importance_weights, polyline_distance
from lrmpc.sim import CrowdSim
from lrmpc.sim.scenario import scenario_from_dict
from lrmpc.sim.types import HumanArrays, Observation, RobotState, StaticObstacles


def test_reaches_the_goal_in_an_empty_arena():
    s = scenario_from_dict({"crowd": {"n_humans": [0, 0]}, "time_limit": 60.0})
    trace = run_episode(make_planner("mppi"), s, seed=0, episode=0)
    assert trace.outcome == "success"
    straight = math.dist((8, 8), (-8, -8))
    length = np.linalg.norm(np.diff(trace.robot_positions, axis=0), axis=1).sum()
    assert length < straight * 1.05 and trace.time_s < straight / 1.0 + 3.0


def test_goes_around_a_static_obstacle_on_the_straight_line():
    s = scenario_from_dict(
        {"crowd": {"n_humans": [0, 0]}, "obstacles": [{"center": [0.0, 0.0], "radius": 1.5}], "time_limit": 80.0}
    )
    trace = run_episode(make_planner("mppi"), s, seed=0, episode=0)
    assert trace.outcome == "success"
    assert np.linalg.norm(trace.robot_positions, axis=1).min() > 1.5 + 0.3


@pytest.mark.parametrize("guide", ["multi-rrt", "goal"])
def test_avoids_a_head_on_walker(guide):
    """A human who does not see the robot walks its straight line towards it at 1 m/s."""
    s = scenario_from_dict(
        {
            "robot": {"start": [-6.0, 0.0], "goal": [6.0, 0.0]},
            "crowd": {"n_humans": [1, 1], "aware": False},
            "time_limit": 60.0,
        }
    )
    sim = CrowdSim(s, seed=0)
    sim.human_positions[:] = [[5.0, 0.0]]
    sim.human_goals[:] = [[-9.5, 0.0]]
    planner = make_planner("mppi", guide=guide)
    planner.reset(seed=0)
    dmin = np.inf
    while sim.outcome is None:
        dmin = min(dmin, sim.step(planner.act(sim.observe()).velocity).min_human_distance)
    assert sim.outcome == "success"
    assert dmin > 0.6


def test_importance_weights_by_hand():
    lam = 0.5
    w = importance_weights(np.array([3.0, 3.0 + lam * math.log(2), 50.0]), lam)
    np.testing.assert_allclose(w, [2 / 3, 1 / 3, 0.0], atol=1e-12)
    np.testing.assert_allclose(importance_weights(np.array([1.0, 1.0]), 0.1), [0.5, 0.5])


class LinearCost(MPPIPlanner):
    """Cost = the sum of each sequence's x-velocities (the critics replaced by a hand-checkable one)."""

    def trajectory_costs(self, obs, controls, path, predictions):
        return controls[..., 0].sum(axis=1)


def test_the_update_is_the_weighted_average_of_the_samples():
    cfg = MPPIConfig(samples=3, horizon_s=0.5, noise_std=0.1, temperature=1.0, gamma=0.0, guide="goal")
    planner = LinearCost(cfg)
    planner.reset(seed=4)
    robot = RobotState(np.zeros(2), np.zeros(2), 0.3, 1.0, np.array([0.0, 0.4]))
    obs = Observation(0.0, robot, HumanArrays.empty(), StaticObstacles(), 0.25, 5.0)
    u = planner.act(obs).velocity
    # by hand: the nominal is v towards the goal, min(1, 0.4 / (2 * 0.25)) = 0.8 in y, at both steps
    nominal = np.array([[0.0, 0.8], [0.0, 0.8]])
    noise = np.random.default_rng(4).normal(0.0, 0.1, (3, 2, 2))
    noise[0] = 0.0
    samples = nominal + noise  # all inside the 1 m/s disc
    assert np.all(np.linalg.norm(samples, axis=-1) < 1.0)
    cost = samples[..., 0].sum(axis=1)
    w = np.exp(-(cost - cost.min())) / np.exp(-(cost - cost.min())).sum()
    np.testing.assert_allclose(u, (w[:, None] * samples[:, 0]).sum(axis=0), atol=1e-12)


def test_polyline_distance_by_hand():
    path = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    pts = np.array([[1.0, 1.0], [3.0, 3.0], [-1.0, 0.0]])
    np.testing.assert_allclose(polyline_distance(pts, path), [1.0, math.sqrt(2), 1.0])


def test_everything_from_the_observation():
    """Another control period and speed change the rollouts (nothing assumes 0.25 s or 1 m/s)."""
    planner = make_planner("mppi", guide="goal")
    assert isinstance(planner, Planner)
    robot = RobotState(np.zeros(2), np.zeros(2), 0.3, 0.5, np.array([10.0, 0.0]))
    for dt in (0.1, 0.4):
        planner.reset(seed=0)
        obs = Observation(0.0, robot, HumanArrays.empty(), StaticObstacles(), dt, 3.0)
        v = planner.act(obs, explain=True)
        assert np.linalg.norm(v.velocity) <= 0.5 + 1e-12 and v.velocity[0] > 0.4
        assert len(v.explanation["predicted_trajectory"]) == round(3.0 / dt) + 1


@pytest.mark.parametrize(
    "option, value, message",
    [
        ("samples", 0, "samples must be an integer >= 1"),
        ("temperature", 0.0, "temperature must be a positive number"),
        ("w_human", -1.0, "w_human must be a number >= 0"),
        ("guide", "astar", "guide must be one of multi-rrt, goal"),
    ],
)
def test_bad_options_name_themselves(option, value, message):
    with pytest.raises(ValueError, match=message):
        make_planner("mppi", **{option: value})
