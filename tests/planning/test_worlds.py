"""Every registered planner works in worlds unlike the paper's arena (a fast slice of
``benchmarks/world_sweep.py``): crowd-free worlds of other sizes, shapes, sensors, control periods
and robot sizes, where each must reach its goal; and the world's values reach the planners only
through the observation."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("casadi")

from lrmpc.eval.episode import run_episode  # noqa: E402
from lrmpc.planning.registry import make_planner, method_names  # noqa: E402
from lrmpc.sim.scenario import CrowdConfig, ObstacleConfig, RobotConfig, ScenarioConfig  # noqa: E402
from lrmpc.sim.types import HumanArrays, Observation, RobotState, StaticObstacles  # noqa: E402

NO_CROWD = CrowdConfig(n_humans=(0, 0))
WORLDS = {
    # 30 x 12 m, start and goal beyond +-10 m, control period 0.1 s
    "corridor-30x12-dt0.1": ScenarioConfig(
        name="corridor",
        arena_size=(30.0, 12.0),
        dt=0.1,
        robot=RobotConfig(start=(-13, 1), goal=(-2, -1)),
        crowd=NO_CROWD,
    ),
    # 40 x 40 m, an 8 m sensor, off the diagonal
    "open-40x40-8m": ScenarioConfig(
        name="open",
        arena_size=(40.0, 40.0),
        robot=RobotConfig(start=(-17, -15), goal=(-3, -4), sensing_range=8.0),
        crowd=NO_CROWD,
    ),
    # 12 x 12 m, a 3 m sensor, a 0.4 m robot, one obstacle on the way
    "small-12x12-3m-obstacle": ScenarioConfig(
        name="small",
        arena_size=(12.0, 12.0),
        robot=RobotConfig(start=(-5, -4), goal=(4.5, 5), radius=0.4, sensing_range=3.0),
        obstacles=(ObstacleConfig(center=(0.0, 0.5), radius=1.0),),
        crowd=NO_CROWD,
    ),
}


@pytest.mark.parametrize("world", list(WORLDS))
@pytest.mark.parametrize("method", method_names())
def test_every_method_reaches_the_goal_in_crowd_free_worlds(method, world):
    scenario = WORLDS[world]
    trace = run_episode(make_planner(method), scenario, seed=3, episode=0)
    assert trace.outcome == "success", f"{method} in {world}: {trace.outcome} after {trace.time_s:.1f} s"
    assert trace.guard_counts.get("planner_error", 0) == 0


def _obs(sensing_range, bounds, goal=(30.0, 0.0), position=(-15.0, 0.0)):
    robot = RobotState(np.asarray(position, float), np.zeros(2), 0.3, 1.0, np.asarray(goal, float))
    return Observation(0.0, robot, HumanArrays.empty(), StaticObstacles(), 0.1, sensing_range, bounds)


def test_candidates_look_ahead_and_dt_follow_the_observation():
    from lrmpc.planning.hr_mpc import HRMPCPlanner

    for sensing in (3.0, 8.0):
        planner = HRMPCPlanner()
        obs = _obs(sensing, (-20.0, -20.0, 40.0, 20.0))
        ex = planner.act(obs, explain=True).explanation
        reach = np.linalg.norm(ex["candidates"] - obs.robot.position, axis=1)
        assert reach.max() == pytest.approx(sensing)  # the outer ring and the guide point at the sensing range
        np.testing.assert_allclose(ex["guide_waypoint"], [-15.0 + sensing, 0.0])
        assert planner._controller.config.dt == pytest.approx(0.1)


@pytest.mark.parametrize("method", ["lr-mpc-paper", "lr-mpc"])
def test_a_shorter_sensor_than_the_penns_scores_candidates_as_its_training_sensor(method):
    """With a 3 m sensor (the PENNs learned with 5 m) the candidates stay within the 3 m that is sensed,
    and with nothing sensed the PENN scores them exactly as through its 5 m training sensor."""
    planner = make_planner(method)
    bounds = (-20.0, -20.0, 40.0, 20.0)
    with pytest.warns(RuntimeWarning, match="sees only 3 m"):
        ex = planner.act(_obs(3.0, bounds), explain=True).explanation
    reach = np.linalg.norm(ex["candidates"] - (-15.0, 0.0), axis=1)
    assert reach.max() == pytest.approx(3.0)
    trained = planner.risk_model.score(_obs(5.0, bounds), ex["candidates"], ex["guide_waypoint"])
    np.testing.assert_allclose(ex["mu"], trained.mean, rtol=1e-6)


def test_multi_rrt_guide_plans_in_the_known_map_or_around_robot_and_goal():
    from lrmpc.planning.hr_mpc import HRMPCPlanner

    wall = StaticObstacles(np.array([[0.0, 0.0]]), np.array([3.0]))
    for bounds in ((-20.0, -20.0, 40.0, 20.0), None):  # start and goal far outside the paper's +-10 m
        planner = HRMPCPlanner.from_overrides(guide="multi-rrt")
        obs = _obs(5.0, bounds)
        obs = Observation(0.0, obs.robot, obs.humans, wall, 0.25, 5.0, bounds)
        path = planner.act(obs, explain=True).explanation["global_path"]
        np.testing.assert_allclose(path[0], obs.robot.position)
        np.testing.assert_allclose(path[-1], obs.robot.goal)
        # the path goes around the obstacle at the origin
        seg = np.linspace(path[:-1], path[1:], 50).reshape(-1, 2)
        assert np.linalg.norm(seg, axis=1).min() >= 3.0 + 0.3


def test_a_robot_off_the_map_still_gets_a_path_and_never_aims_further_off():
    from lrmpc.planning.hr_mpc import HRMPCPlanner
    from lrmpc.sim.types import planning_region

    bounds = (-6.0, -6.0, 6.0, 6.0)
    obs = _obs(3.0, bounds, goal=(4.5, 5.0), position=(-7.3, -5.1))  # 1.3 m beyond the map's left edge
    # the map grown by the sensing range around the robot; the goal inside it changes nothing
    assert planning_region(obs) == (-10.3, -8.1, 6.0, 6.0)
    assert planning_region(_obs(3.0, bounds, goal=(4.5, 5.0), position=(0.0, 0.0))) == bounds
    planner = HRMPCPlanner.from_overrides(guide="multi-rrt")
    ex = planner.act(obs, explain=True).explanation
    np.testing.assert_allclose(ex["global_path"][0], obs.robot.position)
    c = ex["candidates"]
    assert c[:, 0].min() >= -6.0 + 0.3 and c[:, 1].min() >= -6.0 + 0.3  # on the map, less the robot radius
    assert ex["chosen"][0] >= -6.0 + 0.3


def test_progress_check_recovers_a_robot_that_does_not_get_closer():
    from lrmpc.planning.hr_mpc import HRMPCPlanner

    planner = HRMPCPlanner.from_overrides(stall_window_s=4.0, guide="multi-rrt")
    restarts = []
    planner.guide.restart = lambda: restarts.append(True)
    robot = RobotState(np.zeros(2), np.zeros(2), 0.3, 1.0, np.array([8.0, 0.0]))
    states = []
    for k in range(40):  # the robot stays where it is for 10 s (dt 0.25)
        obs = Observation(k * 0.25, robot, HumanArrays.empty(), StaticObstacles(), 0.25, 5.0, None)
        states.append(planner._check_progress(obs))
    assert restarts == [True, True]  # after 4 s and after 8 s without 0.5 m of progress
    assert not any(states[:16]) and states[16] and not states[24]  # recovering for 2 s after each stall
    assert planner._recoveries == 2
    planner.reset()
    assert planner._recoveries == 0


def test_attn_rnn_sees_any_world_in_its_training_frame():
    """A scene rotated and moved elsewhere (a goal 30 m away in another direction) is shown to the
    policy as the same scene in its training arena: the same command, rotated back; in the
    training arena itself the frame changes nothing."""
    from lrmpc.planning.attn_rnn import TrainingFrame

    frame = TrainingFrame(start=(-8, -8), goal=(8, 8), diagonal=float(np.hypot(20, 20)), sensing_range=5.0)
    rng = np.random.default_rng(4)
    hp, hv = rng.uniform(-3, 3, (4, 2)), rng.normal(0, 0.5, (4, 2))

    def scene(R, t, start, goal):
        robot = RobotState(R @ start + t, R @ np.array([0.3, 0.2]), 0.3, 1.0, R @ goal + t)
        humans = HumanArrays((hp + start) @ R.T + t, hv @ R.T, np.full(4, 0.3), np.arange(4))
        obstacles = StaticObstacles((np.array([[2.0, 1.5]]) + start) @ R.T + t, [1.0])
        return Observation(0.0, robot, humans, obstacles, 0.25, 5.0, None)

    paper = scene(np.eye(2), np.zeros(2), np.array([-8.0, -8.0]), np.array([8.0, 8.0]))
    assert frame.to_training(paper) is paper  # identity in the training arena
    a = 1.1
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    elsewhere = scene(R, np.array([40.0, -25.0]), np.array([-8.0, -8.0]), np.array([8.0, 8.0]))
    frame.reset()
    seen = frame.to_training(elsewhere)
    np.testing.assert_allclose(seen.robot.position, paper.robot.position, atol=1e-9)
    np.testing.assert_allclose(seen.robot.velocity, paper.robot.velocity, atol=1e-9)
    np.testing.assert_allclose(seen.humans.positions, paper.humans.positions, atol=1e-9)
    np.testing.assert_allclose(seen.humans.velocities, paper.humans.velocities, atol=1e-9)
    np.testing.assert_allclose(seen.obstacles.centers, paper.obstacles.centers, atol=1e-9)
    np.testing.assert_allclose(frame.to_world(np.array([1.0, 0.0])), R @ [1.0, 0.0], atol=1e-12)
    # a goal farther than the training arena's diagonal is shown at that distance, same bearing
    far = scene(np.eye(2), np.zeros(2), np.array([-8.0, -8.0]), np.array([60.0, 60.0]))
    frame.reset()
    seen = frame.to_training(far)
    assert np.linalg.norm(seen.robot.goal - seen.robot.position) == pytest.approx(np.hypot(20, 20))
