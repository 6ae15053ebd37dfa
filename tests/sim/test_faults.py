"""Observation fault injection: each fault does what it says, is seeded per episode, and leaves the truth alone."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lrmpc.eval.episode import run_episode
from lrmpc.planning.registry import make_planner
from lrmpc.sim.faults import FaultConfigError, FaultInjector, ObservationFaults, parse_noise
from lrmpc.sim.scenario import load_scenario
from lrmpc.sim.simulator import CrowdSim
from lrmpc.sim.types import HumanArrays, Observation, RobotState, StaticObstacles


def make_obs(positions, velocities=None, *, t=0.0, robot_at=(0.0, 0.0)) -> Observation:
    positions = np.asarray(positions, float).reshape(-1, 2)
    n = len(positions)
    velocities = np.zeros((n, 2)) if velocities is None else np.asarray(velocities, float).reshape(-1, 2)
    robot = RobotState(np.array(robot_at, float), np.array([0.5, 0.0]), 0.3, 1.0, np.array([5.0, 0.0]))
    humans = HumanArrays(positions, velocities, np.full(n, 0.3), np.arange(n))
    return Observation(t, robot, humans, StaticObstacles(), 0.25, 5.0)


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("free-aware").replace(time_limit=8.0)


def test_no_faults_is_the_identity(scenario):
    obs = make_obs([[1.0, 2.0]])
    inj = FaultInjector(ObservationFaults(), seed=0, episode=0)
    assert inj(obs) is obs and not ObservationFaults().active and ObservationFaults().label() == "none"
    a = run_episode(make_planner("sf"), scenario, seed=1, episode=2)
    b = run_episode(make_planner("sf"), scenario, seed=1, episode=2, faults=ObservationFaults())
    assert np.array_equal(a.robot_positions, b.robot_positions) and a.outcome == b.outcome


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"noise_sigma": -0.1}, "obs-noise"),
        ({"noise_sigma": float("nan")}, "obs-noise"),
        ({"noise_mode": "percent"}, "noise_mode"),
        ({"dropout": 1.5}, "dropout"),
        ({"dropout": -0.1}, "dropout"),
        ({"latency_steps": -1}, "latency-steps"),
        ({"latency_steps": 1.5}, "latency-steps"),
        ({"latency_steps": True}, "latency-steps"),
        ({"glitch": 2.0}, "glitch"),
    ],
)
def test_out_of_range_settings_name_the_option(kwargs, match):
    with pytest.raises(FaultConfigError, match=match):
        ObservationFaults(**kwargs)


def test_from_dict_round_trip_and_unknown_keys():
    f = ObservationFaults(noise_sigma=0.05, dropout=0.2, latency_steps=3, glitch=0.01)
    assert ObservationFaults.from_dict(json.loads(json.dumps(f.to_dict()))) == f
    assert ObservationFaults.from_dict(None) == ObservationFaults()
    with pytest.raises(FaultConfigError, match="unknown fault setting 'sigma'"):
        ObservationFaults.from_dict({"sigma": 0.1})
    assert f.label() == "noise 5% + dropout 0.2 + latency 3 steps + glitch 0.01"


@pytest.mark.parametrize(
    ("text", "expected"),
    [("0", (0.0, "relative")), ("0.05", (0.05, "relative")), ("5%", (0.05, "relative")), ("0.1m", (0.1, "absolute"))],
)
def test_parse_noise(text, expected):
    sigma, mode = parse_noise(text)
    assert sigma == pytest.approx(expected[0]) and mode == expected[1]


@pytest.mark.parametrize("text", ["-0.1", "five", "5%%", "0.1 km", ""])
def test_parse_noise_rejects(text):
    with pytest.raises(FaultConfigError, match="--obs-noise"):
        parse_noise(text)


def _errors(faults, obs, n=4000):
    inj = FaultInjector(faults, seed=3, episode=1)
    out = [inj(obs) for _ in range(n)]
    dp = np.stack([o.humans.positions - obs.humans.positions for o in out])  # (n, M, 2)
    dv = np.stack([o.humans.velocities - obs.humans.velocities for o in out])
    return out, dp, dv


def test_relative_noise_scales_with_range_and_speed():
    # two humans: 1 m and 4 m from the robot, speeds 0.5 and 0 m/s
    obs = make_obs([[1.0, 0.0], [0.0, 4.0]], [[0.5, 0.0], [0.0, 0.0]], robot_at=(0.0, 0.0))
    out, dp, dv = _errors(ObservationFaults(noise_sigma=0.05), obs)
    std_p = dp.std(axis=0)  # (M, 2) per human and axis
    assert np.allclose(std_p[0], 0.05 * 1.0, rtol=0.1) and np.allclose(std_p[1], 0.05 * 4.0, rtol=0.1)
    assert np.allclose(dp.mean(axis=0), 0.0, atol=0.02)
    std_v = dv.std(axis=0)
    assert np.allclose(std_v[0], 0.05 * 0.5, rtol=0.1) and np.all(std_v[1] == 0.0)
    o = out[0]  # the robot, ids, radii, obstacles and time are untouched
    assert o.robot is obs.robot and o.time == obs.time and np.array_equal(o.humans.ids, obs.humans.ids)
    assert np.array_equal(o.humans.radii, obs.humans.radii)


def test_absolute_noise_is_the_same_at_every_range():
    obs = make_obs([[1.0, 0.0], [0.0, 4.0]], [[0.5, 0.0], [0.0, 0.0]])
    _, dp, dv = _errors(ObservationFaults(noise_sigma=0.1, noise_mode="absolute"), obs)
    assert np.allclose(dp.std(axis=0), 0.1, rtol=0.1) and np.allclose(dv.std(axis=0), 0.1, rtol=0.1)


def test_the_input_observation_is_not_modified():
    obs = make_obs([[1.0, 0.0]], [[0.5, 0.0]])
    before = obs.humans.positions.copy()
    FaultInjector(ObservationFaults(noise_sigma=0.5, glitch=1.0))(obs)
    assert np.array_equal(obs.humans.positions, before)


@pytest.mark.parametrize("p", [0.0, 0.3, 1.0])
def test_dropout_misses_each_detection_with_probability_p(p):
    m = 10
    obs = make_obs(np.column_stack([np.arange(m, dtype=float) + 1, np.zeros(m)]))
    inj = FaultInjector(ObservationFaults(dropout=p), seed=0, episode=5)
    kept = []
    for _ in range(1000):
        o = inj(obs)
        assert np.array_equal(o.humans.positions, obs.humans.positions[o.humans.ids])  # rows stay together
        kept.append(len(o.humans))
    missed = 1 - np.mean(kept) / m
    assert missed == pytest.approx(p, abs=0.02)
    assert inj.counts["dropped"] == sum(m - k for k in kept)


def test_latency_hands_over_the_humans_sensed_k_steps_earlier(scenario):
    k = 3
    sim = CrowdSim(scenario, seed=0, episode=0)
    inj = FaultInjector(ObservationFaults(latency_steps=k))
    truth, seen = [], []
    for _ in range(10):
        obs = sim.observe()
        truth.append(obs)
        seen.append(inj(obs))
        sim.step(np.array([0.5, 0.0]))
    for t, o in enumerate(seen):
        src = truth[max(t - k, 0)]
        assert np.array_equal(o.humans.positions, src.humans.positions)
        assert np.array_equal(o.humans.ids, src.humans.ids)
        assert o.time == truth[t].time and np.array_equal(o.robot.position, truth[t].robot.position)
    assert not np.array_equal(seen[-1].humans.positions, truth[-1].humans.positions)
    assert inj.counts["stale_steps"] == 9


def test_glitch_puts_a_nan_in_the_observation():
    obs = make_obs([[1.0, 0.0], [2.0, 0.0]])
    inj = FaultInjector(ObservationFaults(glitch=0.5), seed=0, episode=0)
    nans = [not np.isfinite(inj(obs).humans.positions).all() for _ in range(400)]
    assert 0.4 < np.mean(nans) < 0.6 and inj.counts["glitches"] == sum(nans)
    empty = make_obs(np.zeros((0, 2)))
    assert FaultInjector(ObservationFaults(glitch=1.0))(empty).humans.positions.shape == (0, 2)


ALL = ObservationFaults(noise_sigma=0.05, dropout=0.2, latency_steps=2, glitch=0.05)


def test_faults_are_a_function_of_seed_and_episode():
    obs = make_obs([[1.0, 0.0], [0.0, 3.0], [2.0, 2.0]], [[0.5, 0.0], [0.0, 1.0], [0.3, 0.3]])

    def run(seed, episode):
        inj = FaultInjector(ALL, seed=seed, episode=episode)
        return [inj(obs).humans.positions.copy() for _ in range(30)]

    a, b, c = run(0, 1), run(0, 1), run(0, 2)
    assert all(np.array_equal(x, y, equal_nan=True) for x, y in zip(a, b))
    assert not all(x.shape == y.shape and np.array_equal(x, y, equal_nan=True) for x, y in zip(a, c))
    inj = FaultInjector(ALL, seed=0, episode=1)
    first = [inj(obs).humans.positions.copy() for _ in range(30)]
    inj.reset(seed=0, episode=1)
    again = [inj(obs).humans.positions.copy() for _ in range(30)]
    assert all(np.array_equal(x, y, equal_nan=True) for x, y in zip(first, again))


def test_faults_never_change_the_crowd(scenario):
    """The simulator's own streams are untouched: the humans move the same with and without faults
    as long as the robot does (a planner that ignores humans)."""

    class Straight:
        name = "straight"

        def reset(self, *, seed=None):
            pass

        def act(self, obs, *, explain=False):
            from lrmpc.planning.base import Action

            return Action(velocity=np.array([0.0, 0.0]))

    a = run_episode(Straight(), scenario, seed=0, episode=3)
    b = run_episode(Straight(), scenario, seed=0, episode=3, faults=ALL)
    assert np.array_equal(a.human_positions, b.human_positions)
    assert b.faults == ALL.to_dict() and b.fault_counts["glitches"] > 0
    assert b.guard_counts["nonfinite_observation"] == b.fault_counts["glitches"] == int(b.fallbacks.sum())


def test_episodes_with_faults_are_reproducible_and_keep_running(scenario):
    a = run_episode(make_planner("orca"), scenario, seed=0, episode=4, faults=ALL)
    b = run_episode(make_planner("orca"), scenario, seed=0, episode=4, faults=ALL)
    assert np.array_equal(a.robot_positions, b.robot_positions) and a.outcome == b.outcome
    assert a.fault_counts == b.fault_counts and a.guard_counts == b.guard_counts
    assert a.outcome in ("success", "collision", "timeout")
    reasons = [r for r in a.fallback_reasons if r is not None]
    assert set(reasons) <= {"nonfinite_observation"} and len(reasons) == a.fault_counts["glitches"]


def test_benchmark_records_with_faults_are_the_same_in_process_and_in_workers(tmp_path, scenario_file):
    from lrmpc.eval import runner
    from lrmpc.eval.records import comparable

    short = scenario_file("short", "time_limit: 10\n")
    recs = {}
    for workers in (1, 2):
        plan = runner.plan_benchmark("orca,sf", str(short), episodes=2, workers=workers, faults=ALL)
        runner.run_benchmark(plan, tmp_path / f"w{workers}")
        records, _ = runner.read_records(tmp_path / f"w{workers}" / runner.EPISODES_FILE)
        recs[workers] = comparable(records)
        config = json.loads((tmp_path / f"w{workers}" / runner.CONFIG_FILE).read_text())
        assert config["faults"] == ALL.to_dict() and config["decision_budget_ms"] is None
    assert recs[1] == recs[2]
    row = json.loads(recs[1][0])
    assert row["obs_noise"] == 0.05 and row["dropout"] == 0.2 and row["latency_steps"] == 2 and row["glitch"] == 0.05
    assert row["n_nonfinite_observations"] >= 0 and row["n_dropped_detections"] > 0
