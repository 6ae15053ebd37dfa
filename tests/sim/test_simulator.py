import numpy as np
import pytest

from lrmpc.sim import CrowdSim, ScenarioError, builtin_scenario, load_scenario
from lrmpc.sim.geometry import pairwise_offsets
from lrmpc.sim.humans import SocialForceConfig, social_force_accelerations
from lrmpc.sim.humans._sf_kernel import social_force_step
from lrmpc.sim.scenario import CrowdConfig, ObstacleConfig, RobotConfig, scenario_from_dict


def drive(sim: CrowdSim, actions):
    robot, humans = [sim.robot_position.copy()], [sim.human_positions.copy()]
    for a in actions:
        if sim.outcome is not None:
            break
        sim.step(a)
        robot.append(sim.robot_position.copy())
        humans.append(sim.human_positions.copy())
    return np.array(robot), np.array(humans)


def wandering_actions(n, seed=5):
    return np.random.default_rng(seed).uniform(-1, 1, size=(n, 2))


@pytest.mark.parametrize("model", ["sf", "orca"])
def test_same_seed_is_bit_identical(model):
    s = builtin_scenario("obstacle-aware").replace(crowd=CrowdConfig(model=model, aware=True))
    acts = wandering_actions(120)
    r1, h1 = drive(CrowdSim(s, seed=7, episode=3), acts)
    r2, h2 = drive(CrowdSim(s, seed=7, episode=3), acts)
    assert np.array_equal(r1, r2) and np.array_equal(h1, h2)
    _, h3 = drive(CrowdSim(s, seed=7, episode=4), acts)
    assert h3.shape != h1.shape or not np.array_equal(h1, h3)


def test_crowd_sampling_respects_constraints():
    s = builtin_scenario("obstacle-unaware")
    sizes = set()
    for ep in range(30):
        sim = CrowdSim(s, seed=0, episode=ep)
        n = sim.n_humans
        sizes.add(n)
        assert 5 <= n <= 30
        for pts in (sim.human_positions, sim.human_goals):
            assert np.all(np.abs(pts) <= 10 - 0.3)
            assert np.all(np.linalg.norm(pts, axis=1) > 1.0 + 0.3)  # not inside the obstacle
            for anchor in (s.robot.start, s.robot.goal):
                assert np.all(np.linalg.norm(pts - anchor, axis=1) >= 1.0)
            _, d = pairwise_offsets(pts, pts)
            np.fill_diagonal(d, np.inf)
            assert d.min() >= 0.6  # no overlaps
    assert len(sizes) > 5


@pytest.mark.parametrize("model", ["sf", "orca"])
def test_unaware_humans_ignore_the_robot(model):
    s = builtin_scenario("free-unaware").replace(crowd=CrowdConfig(model=model, aware=False), time_limit=1000.0)
    # The robot drives through the crowd vs. stands still: humans move identically (until a collision ends it).
    sim_a, sim_b = CrowdSim(s, seed=2, episode=1), CrowdSim(s, seed=2, episode=1)
    sim_a.robot_position = np.array([-9.5, -9.5])  # in a corner, out of everyone's way
    _, h_moving = drive(sim_b, wandering_actions(200))
    _, h_still = drive(sim_a, np.zeros((len(h_moving) - 1, 2)))
    assert np.array_equal(h_moving, h_still[: len(h_moving)])


def one_human_scene(model: str, aware: bool):
    """A human walking along the x axis towards a robot standing at the origin."""
    s = scenario_from_dict(
        {
            "name": "head-on",
            "robot": {"start": [0.0, 0.0], "goal": [8.0, 8.0]},
            "crowd": {"n_humans": [1, 1], "model": model, "aware": aware},
            "time_limit": 20.0,
        }
    )
    sim = CrowdSim(s, seed=0, episode=0)
    sim.human_positions[:] = [[-4.0, 0.02]]
    sim.human_goals[:] = [[4.0, 0.02]]
    sim.human_velocities[:] = [[1.0, 0.0]]
    return sim


@pytest.mark.parametrize("model", ["sf", "orca"])
def test_aware_humans_avoid_a_robot_in_their_way(model):
    lateral = {}
    for aware in (True, False):
        sim = one_human_scene(model, aware)
        ys = []
        for _ in range(40):  # 10 s: long enough for the human to pass the robot
            sim.step(np.zeros(2))
            ys.append(abs(sim.human_positions[0, 1]))
            if sim.outcome:
                break
        lateral[aware] = max(ys)
        if aware:
            assert sim.outcome is None and sim.human_positions[0, 0] > 0.5  # went around, did not stop
        else:
            assert sim.outcome == "collision" and sim.collision_kind == "human"
    assert lateral[True] > 0.5 > 0.05 > lateral[False]


def test_social_force_keeps_humans_apart_and_below_max_speed():
    s = builtin_scenario("obstacle-unaware").replace(time_limit=1e6, crowd=CrowdConfig(n_humans=(30, 30), aware=False))
    sim = CrowdSim(s, seed=11, episode=0)
    sim.robot_position = np.array([50.0, 50.0])  # far outside: never collides, never sensed
    worst_overlap, worst_speed, worst_obstacle = 0.0, 0.0, 0.0
    for _ in range(2000):
        sim.step(np.zeros(2))
        _, d = pairwise_offsets(sim.human_positions, sim.human_positions)
        np.fill_diagonal(d, np.inf)
        worst_overlap = max(worst_overlap, 0.6 - d.min())
        worst_speed = max(worst_speed, np.linalg.norm(sim.human_velocities, axis=1).max())
        worst_obstacle = max(worst_obstacle, 1.3 - np.linalg.norm(sim.human_positions, axis=1).min())
    assert worst_overlap < 0.05  # stated tolerance: 5 cm of body overlap
    assert worst_obstacle < 0.05
    assert worst_speed <= 1.0 + 1e-9


def test_compiled_social_force_matches_numpy_reference():
    rng = np.random.default_rng(0)
    n = 12
    pos, vel = rng.uniform(-5, 5, (n, 2)), rng.uniform(-1, 1, (n, 2))
    radii, goals, vpref = np.full(n, 0.3), rng.uniform(-5, 5, (n, 2)), np.full(n, 1.0)
    robot = np.array([[0.5, 0.5]])
    obs_c, obs_r = np.array([[0.0, 0.0]]), np.array([1.0])
    cfg = SocialForceConfig()
    acc = social_force_accelerations(
        pos,
        vel,
        radii,
        goals,
        vpref,
        cfg,
        others_pos=robot,
        others_radii=np.array([0.3]),
        obstacle_centers=obs_c,
        obstacle_radii=obs_r,
        half_extent=(10.0, 10.0),
    )
    new_v = vel + 0.25 * acc
    speed = np.linalg.norm(new_v, axis=1, keepdims=True)
    new_v = np.where(speed > 1.0, new_v / speed, new_v)
    p, v = social_force_step(
        pos,
        vel,
        radii,
        goals,
        vpref,
        1.0,
        0.25,
        cfg.tau,
        cfg.A,
        cfg.B,
        cfg.lam,
        cfg.A_obs,
        cfg.B_obs,
        cfg.A_wall,
        cfg.B_wall,
        cfg.cutoff,
        robot,
        np.array([0.3]),
        obs_c,
        obs_r,
        10.0,
        10.0,
        True,
    )
    np.testing.assert_allclose(v, new_v, atol=1e-12)
    np.testing.assert_allclose(p, pos + 0.25 * new_v, atol=1e-12)


def empty_scene(**robot):
    return builtin_scenario("free-unaware").replace(
        crowd=CrowdConfig(n_humans=(0, 0), aware=False), robot=RobotConfig(**robot), time_limit=50.0
    )


def test_fast_robot_cannot_tunnel_through_a_human():
    s = scenario_from_dict(
        {
            "robot": {"start": [-1.2, 0.0], "goal": [8.0, 8.0], "v_max": 20.0},
            "crowd": {"n_humans": [1, 1], "aware": False},
        }
    )
    sim = CrowdSim(s, seed=0)
    sim.human_positions[:] = [[0.0, 0.0]]
    sim.human_goals[:] = [[0.0, 0.0]]
    result = sim.step(np.array([10.0, 0.0]))  # 2.5 m in one step: both sampled ends are clear (1.2 m, 1.3 m)
    assert np.linalg.norm(sim.robot_position - sim.human_positions[0]) > 0.6
    assert result.outcome == "collision" and result.collision_kind == "human"
    assert result.min_human_distance < 0.1


def test_grazing_pass_is_not_a_collision_and_contact_is():
    for offset, expected in ((0.61, None), (0.59, "collision")):
        s = scenario_from_dict(
            {
                "robot": {"start": [-2.0, offset], "goal": [8.0, 8.0], "v_max": 20.0},
                "crowd": {"n_humans": [1, 1], "aware": False},
            }
        )
        sim = CrowdSim(s, seed=0)
        sim.human_positions[:] = [[0.0, 0.0]]
        sim.human_goals[:] = [[0.0, 0.0]]
        assert sim.step(np.array([16.0, 0.0])).outcome == expected


def test_obstacle_collision_success_and_timeout():
    s = empty_scene(start=(-3.0, 0.0), goal=(3.0, 0.0)).replace(obstacles=(ObstacleConfig((0.0, 0.0), 1.0),))
    sim = CrowdSim(s, seed=0)
    while sim.outcome is None:
        sim.step(np.array([1.0, 0.0]))
    assert sim.outcome == "collision" and sim.collision_kind == "obstacle"
    # contact at x = -1.3 m happens during the 7th step (-1.5 -> -1.25 m)
    assert sim.robot_position[0] == pytest.approx(-1.25) and sim.steps == 7

    sim = CrowdSim(empty_scene(start=(0.0, 0.0), goal=(2.0, 0.0)), seed=0)
    while sim.outcome is None:
        sim.step(np.array([5.0, 0.0]))  # clipped to 1 m/s
    assert sim.outcome == "success" and sim.time == pytest.approx(1.75)  # within 0.3 m after 1.7 m

    sim = CrowdSim(empty_scene(start=(0.0, 0.0), goal=(2.0, 0.0)).replace(time_limit=5.0), seed=0)
    while sim.outcome is None:
        sim.step(np.zeros(2))
    assert sim.outcome == "timeout" and sim.steps == 20


def test_observation_masks_humans_beyond_sensing_range():
    s = scenario_from_dict({"robot": {"start": [0.0, 0.0], "goal": [8.0, 8.0]}, "crowd": {"n_humans": [3, 3]}})
    sim = CrowdSim(s, seed=0)
    sim.human_positions[:] = [[4.99, 0.0], [0.0, -5.01], [3.0, 3.0]]
    obs = sim.observe()
    assert sorted(obs.humans.ids.tolist()) == [0, 2]
    np.testing.assert_allclose(obs.humans.positions, sim.human_positions[obs.humans.ids])
    assert not obs.humans.positions.flags.writeable or obs.humans.positions is not sim.human_positions


@pytest.mark.parametrize("bad", [np.array([np.nan, 0.0]), np.array([np.inf, 1.0]), np.zeros(3)])
def test_bad_action_raises_clear_error(bad):
    sim = CrowdSim(builtin_scenario("free-aware"), seed=0)
    with pytest.raises(ValueError, match="robot action"):
        sim.step(bad)


def test_human_reaching_goal_draws_a_new_goal():
    sim = CrowdSim(empty_scene(start=(0.0, 0.0), goal=(8.0, 8.0)).replace(crowd=CrowdConfig(n_humans=(1, 1))), seed=0)
    sim.human_goals[:] = sim.human_positions + [0.1, 0.0]
    old = sim.human_goals.copy()
    sim.step(np.zeros(2))
    assert not np.allclose(sim.human_goals, old)


@pytest.mark.parametrize(
    "data, field",
    [
        ({"robot": {"radius": -0.3}}, "robot.radius"),
        ({"crowd": {"radius": -1.0}}, "crowd.radius"),
        ({"crowd": {"n_humans": [10, 5]}}, "crowd.n_humans"),
        ({"crowd": {"n_humans": [5, 900]}}, "crowd.n_humans"),
        ({"crowd": {"model": "boids"}}, "crowd.model"),
        ({"crowd": {"aware": "yes"}}, "crowd.aware"),
        ({"robot": {"start": [50.0, 0.0]}}, "robot.start"),
        ({"obstacles": [{"center": [0, 0], "radius": 0}]}, "obstacles[0].radius"),
        ({"dt": 0}, "dt"),
        ({"arena": 3}, "arena"),
        ({"crowd": {"social_force": {"tau": "x"}}}, "crowd.social_force.tau"),
    ],
)
def test_invalid_scenario_fields_are_named(data, field):
    with pytest.raises(ScenarioError, match=field.replace("[", r"\[").replace("]", r"\]")):
        scenario_from_dict(data)


def test_unknown_scenario_name():
    with pytest.raises(ScenarioError, match="unknown scenario 'nowhere'"):
        load_scenario("nowhere")


def test_scenario_files_yaml_and_json(tmp_path):
    (tmp_path / "s.yaml").write_text(
        "arena_size: [12, 12]\nrobot: {start: [-4, -4], goal: [4, 4]}\n"
        "obstacles: [{center: [0, 0], radius: 0.5}, {center: [2, -2], radius: 0.4}]\n"
        "crowd: {n_humans: [3, 6], model: orca, aware: false}\ntime_limit: 60\n"
    )
    s = load_scenario(tmp_path / "s.yaml")
    assert s.name == "s" and s.arena_size == (12.0, 12.0) and len(s.obstacles) == 2
    assert s.crowd.model == "orca" and s.crowd.aware is False and s.max_steps == 240
    (tmp_path / "t.json").write_text('{"name": "j", "crowd": {"n_humans": [2, 2]}}')
    assert load_scenario(tmp_path / "t.json").crowd.n_humans == (2, 2)
    (tmp_path / "bad.yaml").write_text("crowd: [1, 2")
    with pytest.raises(ScenarioError, match="cannot parse"):
        load_scenario(tmp_path / "bad.yaml")
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario(tmp_path / "missing.yaml")


def test_paper_scenarios_match_the_paper():
    for name in ("free-aware", "obstacle-aware", "free-unaware", "obstacle-unaware"):
        s = builtin_scenario(name)
        assert s.dt == 0.25 and s.time_limit == 200.0 and s.robot.radius == 0.3 and s.robot.v_max == 1.0
        assert s.robot.sensing_range == 5.0 and s.crowd.radius == 0.3 and s.crowd.v_max == 1.0
        assert s.crowd.model == "sf" and s.crowd.aware == name.endswith("-aware")
        assert len(s.obstacles) == (1 if name.startswith("obstacle") else 0)


def test_shipped_example_scenario_file_runs():
    from pathlib import Path

    s = load_scenario(Path(__file__).parents[2] / "docs" / "scenarios" / "narrow-passage-orca.yaml")
    assert s.crowd.model == "orca" and len(s.obstacles) == 2
    sim = CrowdSim(s, seed=0, episode=0)
    for _ in range(20):
        sim.step(np.array([1.0, 0.0]))
    assert np.all(np.isfinite(sim.human_positions))


@pytest.mark.parametrize("walls", [True, False])
def test_social_force_humans_feel_the_arena_walls_only_when_there_are_walls(walls):
    """A walker along the right wall, 0.35 m from it, heading straight for its goal: the wall pushes
    it inward when the arena has walls; in open space (``walls: false``) nothing deflects it."""
    from lrmpc.sim.scenario import scenario_from_dict

    sc = scenario_from_dict({"name": "w", "walls": walls, "crowd": {"n_humans": [1, 1], "model": "sf", "aware": False}})
    sim = CrowdSim(sc, seed=1, episode=0)
    x = sc.arena_size[0] / 2 - 0.35
    sim.human_positions = np.array([[x, 0.0]])
    sim.human_velocities = np.array([[0.0, 1.0]])
    sim.human_goals = np.array([[x, 5.0]])
    sim.step(np.zeros(2))
    if walls:
        assert sim.human_positions[0, 0] < x - 1e-4
    else:
        assert sim.human_positions[0, 0] == pytest.approx(x, abs=1e-12)
