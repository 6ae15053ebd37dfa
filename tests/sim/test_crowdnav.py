"""The CrowdNav presets and the circle / square crossing layouts (docs/crowdnav.md)."""

import math

import numpy as np
import pytest

from lrmpc.cli.main import main
from lrmpc.sim import CrowdSim, ScenarioError, load_scenario
from lrmpc.sim.scenario import SCENARIO_NAMES, scenario_from_dict


def crowdnav_reference_velocities(sim: CrowdSim) -> np.ndarray:
    """CrowdNav's ORCA human policy (``crowd_sim/envs/policy/orca.py``), call for call: for each human
    an RVO2 simulator of its own (neighbour distance 10, 10 neighbours, horizons 5 s, radii + 0.01),
    itself first with its preferred velocity (a unit vector to its goal, shortened inside 1 m), every
    other human at its position and velocity with preferred velocity zero; one step; its velocity."""
    import pyrvo

    pos, vel, goals = sim.human_positions, sim.human_velocities, sim.human_goals
    out = np.empty_like(vel)
    for i in range(len(pos)):
        rvo = pyrvo.RVOSimulator(sim.dt, 10.0, 10, 5.0, 5.0, 0.3, 1.0)
        order = [i] + [j for j in range(len(pos)) if j != i]
        for j in order:
            k = rvo.add_agent((float(pos[j, 0]), float(pos[j, 1])))
            rvo.set_agent_radius(k, 0.3 + 0.01)
            rvo.set_agent_max_speed(k, 1.0)
            rvo.set_agent_velocity(k, (float(vel[j, 0]), float(vel[j, 1])))
            rvo.set_agent_pref_velocity(k, (0.0, 0.0))
        to_goal = goals[i] - pos[i]
        d = np.linalg.norm(to_goal)
        pref = to_goal / d if d > 1 else to_goal
        rvo.set_agent_pref_velocity(0, (float(pref[0]), float(pref[1])))
        rvo.do_step()
        v = rvo.get_agent_velocity(0)
        out[i] = (v.x, v.y)
    return out


@pytest.mark.parametrize("name", ["crowdnav-circle", "crowdnav-square"])
def test_humans_move_as_crowdnavs_per_human_orca(name):
    sim = CrowdSim(load_scenario(name), seed=0, episode=4)
    rng = np.random.default_rng(1)
    checked = 0
    for _ in range(40):
        expected = crowdnav_reference_velocities(sim)
        before = sim.human_positions.copy()
        sim.step(rng.uniform(-0.3, 0.3, 2))  # the robot: invisible to the humans
        np.testing.assert_allclose(sim.human_velocities, expected, atol=2e-5)
        np.testing.assert_allclose(sim.human_positions, before + expected * sim.dt, atol=2e-5)
        checked += int(np.linalg.norm(expected, axis=1).max() > 0.5)
        if sim.outcome is not None:
            break
    assert checked > 10  # the humans were walking, not standing


def test_circle_layout_mirrors_noisy_starts_and_keeps_the_gap():
    s = load_scenario("crowdnav-circle")
    lay = s.crowd.layout
    for ep in range(40):
        sim = CrowdSim(s, seed=0, episode=ep)
        p, g = sim.human_positions, sim.human_goals
        assert p.shape == (5, 2)
        np.testing.assert_array_equal(g, -p)
        box = np.abs(p - lay.radius * p / np.linalg.norm(p, axis=1, keepdims=True))  # offset from the circle
        assert np.all(np.linalg.norm(p, axis=1) <= lay.radius + lay.noise / math.sqrt(2) + 1e-9)
        assert np.all(box <= lay.noise / 2 * math.sqrt(2) + 1e-9)
        agents_p = np.vstack([s.robot.start, p])
        agents_g = np.vstack([s.robot.goal, g])
        for i in range(5):  # each start clear of the earlier agents' starts and goals
            earlier = np.vstack([agents_p[: i + 1], agents_g[: i + 1]])
            assert np.linalg.norm(earlier - p[i], axis=1).min() >= 0.3 + 0.3 + 0.2 - 1e-9


def test_square_layout_crosses_from_one_half_to_the_other():
    s = load_scenario("crowdnav-square")
    sides = []
    for ep in range(40):
        sim = CrowdSim(s, seed=0, episode=ep)
        p, g = sim.human_positions, sim.human_goals
        assert np.all(np.abs(p) <= 5.0) and np.all(np.abs(g) <= 5.0)
        assert np.all(np.sign(p[:, 0]) == -np.sign(g[:, 0]))
        sides += list(np.sign(p[:, 0]))
    assert 0.3 < np.mean(np.array(sides) > 0) < 0.7


def test_humans_stay_at_their_goals_and_everything_is_sensed():
    s = load_scenario("crowdnav-circle").replace(time_limit=60.0)
    sim = CrowdSim(s, seed=0, episode=2)
    goals = sim.human_goals.copy()
    robot_far = np.array([0.0, -4.0])
    for _ in range(200):
        sim.step(np.zeros(2))
        obs = sim.observe()
        assert len(obs.humans) == 5 and obs.bounds is None
    np.testing.assert_array_equal(sim.human_goals, goals)
    assert np.linalg.norm(sim.human_positions - goals, axis=1).max() < 0.3
    assert np.allclose(sim.robot_position, robot_far)


def test_timeout_after_96_steps_and_paper_scenarios_stay_all():
    s = load_scenario("crowdnav-circle")
    assert s.max_steps == 96 and s.dt == 0.25
    assert "crowdnav-circle" not in SCENARIO_NAMES and len(SCENARIO_NAMES) == 4


def test_a_user_file_can_use_a_larger_circle(tmp_path, capsys):
    assert main(["scenario", "crowdnav-circle"]) == 0
    text = capsys.readouterr().out
    path = tmp_path / "copy.yaml"
    path.write_text(text)
    assert load_scenario(path).replace(name="crowdnav-circle") == load_scenario("crowdnav-circle")
    import yaml

    data = yaml.safe_load(text)
    data["crowd"]["layout"]["radius"] = 6.0
    data["crowd"]["n_humans"] = [12, 12]
    data["robot"]["start"], data["robot"]["goal"] = [0.0, -6.0], [0.0, 6.0]
    data["arena_size"] = [16.0, 16.0]
    sim = CrowdSim(scenario_from_dict(data), seed=3, episode=0)
    assert sim.n_humans == 12
    assert np.all(np.abs(np.linalg.norm(sim.human_positions, axis=1) - 6.0) <= 0.5 * math.sqrt(2) + 1e-9)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"layout": {"kind": "spiral"}}, "crowd.layout.kind must be one of uniform, circle, square"),
        ({"layout": {"kind": "circle", "radius": -1}}, "crowd.layout.radius must be positive"),
        ({"layout": {"kind": "circle", "radius": 1.0}, "n_humans": [20, 20]}, "does not fit on the crowd.layout"),
        ({"at_goal": "vanish"}, "crowd.at_goal must be 'redraw' or 'stay'"),
    ],
)
def test_bad_layouts_name_the_field(change, message):
    with pytest.raises(ScenarioError, match=message):
        scenario_from_dict({"crowd": change})
