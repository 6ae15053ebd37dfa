"""The reactive baselines ``orca`` and ``sf`` through the Planner protocol."""

import numpy as np
import pytest

from lrmpc.eval.episode import run_episode
from lrmpc.planning import Planner, UnknownMethodError, make_planner
from lrmpc.sim.scenario import scenario_from_dict
from lrmpc.sim.types import HumanArrays, Observation, RobotState, StaticObstacles


def empty_arena():
    return scenario_from_dict({"name": "empty", "crowd": {"n_humans": [0, 0]}, "time_limit": 60.0})


@pytest.mark.parametrize("method", ["orca", "sf"])
def test_reaches_the_goal_in_an_empty_arena(method):
    trace = run_episode(make_planner(method), empty_arena(), seed=0, episode=0)
    assert trace.outcome == "success"
    straight = np.linalg.norm(np.subtract((8, 8), (-8, -8)))
    length = np.linalg.norm(np.diff(trace.robot_positions, axis=0), axis=1).sum()
    assert length < straight * 1.02
    assert trace.time_s < straight / 1.0 + 2.0


@pytest.mark.parametrize("method", ["orca", "sf"])
def test_goes_around_the_static_obstacle(method):
    s = scenario_from_dict(
        {"crowd": {"n_humans": [0, 0]}, "obstacles": [{"center": [0.0, 0.0], "radius": 1.0}], "time_limit": 80.0}
    )
    trace = run_episode(make_planner(method), s, seed=0, episode=0)
    assert trace.outcome == "success"
    assert np.linalg.norm(trace.robot_positions, axis=1).min() > 1.3


def obs_with_human(position, velocity, robot_velocity=(1.0, 0.0)):
    robot = RobotState(np.zeros(2), np.array(robot_velocity, float), 0.3, 1.0, np.array([10.0, 0.0]))
    humans = HumanArrays(np.array([position], float), np.array([velocity], float), np.array([0.3]), np.array([0]))
    return Observation(0.0, robot, humans, StaticObstacles(), 0.25, 5.0)


@pytest.mark.parametrize("method", ["orca", "sf"])
def test_avoids_a_single_head_on_human(method):
    """A human walks the robot's straight line towards it; aware=False so only the robot avoids."""
    s = scenario_from_dict(
        {
            "robot": {"start": [-6.0, 0.0], "goal": [6.0, 0.0]},
            "crowd": {"n_humans": [1, 1], "aware": False},
            "time_limit": 60.0,
        }
    )
    from lrmpc.sim import CrowdSim

    sim = CrowdSim(s, seed=0)
    sim.human_positions[:] = [[5.0, 0.0]]
    sim.human_goals[:] = [[-9.5, 0.0]]
    planner = make_planner(method)
    planner.reset(seed=0)
    dmin = np.inf
    while sim.outcome is None:
        result = sim.step(planner.act(sim.observe()).velocity)
        dmin = min(dmin, result.min_human_distance)
    assert sim.outcome == "success"
    assert dmin > 0.6


def test_orca_velocity_is_the_rvo2_answer():
    """Without a human nearby, ORCA returns the preferred velocity towards the goal (clipped)."""
    p = make_planner("orca", pref_noise=0.0)
    obs = obs_with_human((9.0, 9.0), (0.0, 0.0))
    np.testing.assert_allclose(p.act(obs).velocity, [1.0, 0.0], atol=1e-5)
    # A human right ahead coming at the robot: ORCA turns away from the straight line.
    v = p.act(obs_with_human((1.2, 0.0), (-1.0, 0.0))).velocity
    assert abs(v[1]) > 0.1 or v[0] < 0.5


def test_planners_meet_the_protocol_and_registry_errors():
    for name in ("orca", "sf"):
        p = make_planner(name)
        assert isinstance(p, Planner) and p.name == name
    with pytest.raises(UnknownMethodError, match="unknown method 'teleport'"):
        make_planner("teleport")
    with pytest.raises(ValueError, match="unknown option 'speed'"):
        make_planner("orca", speed=3)
