"""Replayed recordings: the loader, the resampling, episodes, the simulator's replay and the true future."""

import numpy as np
import pytest

from lrmpc.cli.main import main
from lrmpc.sim.humans.replay import RecordingError, load_recording, resample_track
from lrmpc.sim.scenario import ScenarioError, builtin_scenario, load_scenario, scenario_from_dict
from lrmpc.sim.simulator import CrowdSim, SimulationError


def write_recording(path, tracks, frame_step=10):
    """``tracks``: {ped_id: (first_frame_index, [(x, y), ...])} written as ``frame ped x y`` rows."""
    rows = []
    for pid, (first, pts) in tracks.items():
        for k, (x, y) in enumerate(pts):
            rows.append(((first + k) * frame_step, pid, x, y))
    rows.sort()
    path.write_text("".join(f"{f}\t{p}.0\t{x:.4f}\t{y:.4f}\n" for f, p, x, y in rows))
    return path


def crossing_scene(tmp_path, n_frames=200):
    """Two pedestrians walking along x at 1 m/s (0.4 m per 0.4 s frame) in a 20 x 12 m scene, one
    appearing late; corner markers fix the extent to x 0..20, y 0..12."""
    tracks = {
        1: (0, [(0.0 + 0.4 * k, 2.0) for k in range(50)]),
        2: (30, [(20.0 - 0.4 * k, 10.0) for k in range(50)]),
        3: (0, [(0.0, 0.0), (0.0, 0.0)]),
        4: (n_frames - 2, [(20.0, 12.0), (20.0, 12.0)]),
    }
    return write_recording(tmp_path / "scene.txt", tracks)


def replay_scenario(path, **crowd):
    return scenario_from_dict({"name": "s", "crowd": {"model": "replay", "file": str(path), **crowd}})


# ---------------------------------------------------------------------- loader
def test_loader_reads_tracks_times_and_extent(tmp_path):
    path = write_recording(
        tmp_path / "r.txt", {7: (2, [(1.0, 2.0), (1.5, 2.5), (2.0, 3.0)]), 9: (0, [(5.0, -1.0)] * 2)}
    )
    rec = load_recording(path)
    assert rec.ids == (7, 9)
    np.testing.assert_allclose(rec.times[0], [0.8, 1.2, 1.6])  # frames 20, 30, 40 of 10-id steps of 0.4 s
    np.testing.assert_allclose(rec.points[0], [[1, 2], [1.5, 2.5], [2, 3]])
    assert rec.extent == (1.0, -1.0, 5.0, 3.0)
    assert rec.duration == pytest.approx(1.6)


@pytest.mark.parametrize(
    "text, row, what",
    [
        ("0\t1\t1.0\t2.0\n10\t1\t1.0\n", 2, "expected 4 values"),
        ("0\t1\t1.0\t2.0\n10\t1\t1.0\t2.0\n20\t1\tabc\t2.0\n", 3, "not a number"),
        ("0\t1\t1.0\t2.0\n0\t1\t1.5\t2.0\n", 2, "appears twice in frame 0"),
        ("0\t1\tnan\t2.0\n", 1, "non-finite"),
        ("0.5\t1\t1.0\t2.0\n", 1, "integers"),
    ],
)
def test_loader_format_errors_name_file_and_row(tmp_path, text, row, what):
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(RecordingError, match=f"bad.txt, row {row}: .*{what}"):
        load_recording(path)


def test_bad_recording_through_the_cli_is_one_line_exit_2(tmp_path, capsys):
    (tmp_path / "bad.txt").write_text("0\t1\t1.0\t2.0\n10\t1\t1.0\n")
    (tmp_path / "s.yaml").write_text("crowd: {model: replay, file: bad.txt}\n")  # relative to the scenario file
    assert main(["scenario", str(tmp_path / "s.yaml")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "bad.txt, row 2" in err
    (tmp_path / "t.yaml").write_text("crowd: {model: replay, file: missing.txt}\n")
    assert main(["scenario", str(tmp_path / "t.yaml")]) == 2
    assert "recording not found" in capsys.readouterr().err


# ---------------------------------------------------------------------- resampling
def test_resampling_against_hand_computed_positions():
    t = np.array([0.0, 0.4, 0.8, 1.2])
    p = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [3.0, 2.0]])
    pos, vel = resample_track(t, p, np.array([0.0, 0.4, 0.6, 0.8, 1.2, 1.3, -0.1]))
    np.testing.assert_allclose(pos[[0, 1, 3, 4]], p[[0, 1, 2, 3]], atol=1e-12)  # passes through the points
    np.testing.assert_allclose(pos[2], (-p[0] + 9 * p[1] + 9 * p[2] - p[3]) / 16, atol=1e-12)  # Catmull-Rom midpoint
    np.testing.assert_allclose(vel[1], (p[2] - p[0]) / 0.8, atol=1e-12)  # central difference at a knot
    np.testing.assert_allclose(vel[0], (p[1] - p[0]) / 0.4, atol=1e-12)  # one-sided at the ends
    assert np.isnan(pos[5:]).all() and np.isnan(vel[5:]).all()  # absent outside the track


def test_resampling_reproduces_a_linear_walk_exactly():
    t = np.arange(6) * 0.4
    p = np.stack([1.0 + 1.2 * t, -0.5 * t], axis=1)
    q = np.linspace(0, 2.0, 17)
    pos, vel = resample_track(t, p, q)
    np.testing.assert_allclose(pos, np.stack([1.0 + 1.2 * q, -0.5 * q], axis=1), atol=1e-12)
    np.testing.assert_allclose(vel, np.tile([1.2, -0.5], (len(q), 1)), atol=1e-12)


# ---------------------------------------------------------------------- scenario and episodes
def test_scenario_resolution_and_roundtrip(tmp_path, capsys):
    crossing_scene(tmp_path)
    (tmp_path / "s.yaml").write_text("name: scene\ncrowd: {model: replay, file: scene.txt}\n")
    s = load_scenario(tmp_path / "s.yaml")
    assert s.arena_size == (20.0, 12.0) and s.crowd.replay.offset == (-10.0, -6.0)
    assert s.crowd.file == str((tmp_path / "scene.txt").resolve()) and s.crowd.aware is False
    assert main(["scenario", str(tmp_path / "s.yaml")]) == 0
    (tmp_path / "copy.yaml").write_text(capsys.readouterr().out)
    assert load_scenario(tmp_path / "copy.yaml") == s
    with pytest.raises(ScenarioError, match="crowd.file is only read by crowd.model replay"):
        scenario_from_dict({"crowd": {"file": "x.txt"}})
    with pytest.raises(ScenarioError, match="give both or neither"):
        scenario_from_dict(
            {"robot": {"start": [0, 0]}, "crowd": {"model": "replay", "file": str(tmp_path / "scene.txt")}}
        )


def test_episodes_follow_the_rules_and_are_reproducible(tmp_path):
    s = replay_scenario(crossing_scene(tmp_path))
    seen = set()
    for k in range(8):
        a, b = CrowdSim(s, seed=3, episode=k), CrowdSim(s, seed=3, episode=k)
        np.testing.assert_array_equal(a.robot_position, b.robot_position)
        assert a.scenario == b.scenario
        d = np.linalg.norm(a.robot_goal - a.robot_position)
        assert d >= 8.0
        assert a.scenario.time_limit == pytest.approx(3.0 * d / 1.0)
        assert (np.abs(a.robot_position) <= np.array([9.0, 5.0]) + 1e-9).all()  # inside the arena less 1 m
        present = ~np.isnan(a.human_positions[:, 0])
        if present.any():
            assert np.linalg.norm(a.human_positions[present] - a.robot_position, axis=1).min() >= 1.0
        # across the main flow (along x): within 30 degrees of the y axis (the scene is 12 m high)
        assert abs(a.robot_goal[1] - a.robot_position[1]) >= np.cos(np.deg2rad(30)) * d - 1e-9
        seen.add(tuple(a.robot_position.round(6)))
    assert len(seen) == 8


def test_simulator_replays_the_recording_on_its_time_grid(tmp_path):
    s = replay_scenario(crossing_scene(tmp_path), replay={"start_time": 10.0, "entry": "as-recorded"})
    sim = CrowdSim(s, seed=0, episode=0)
    rec = load_recording(s.crowd.file)
    j = list(sim._replay.ids).index(2)  # pedestrian 2 appears at frame 30 (12 s)
    for k in range(12):
        t = 10.0 + k * s.dt
        expect, _ = resample_track(rec.times[rec.ids.index(2)], rec.points[rec.ids.index(2)], np.array([t]))
        np.testing.assert_allclose(sim.human_positions[j], expect[0] + (-10.0, -6.0), atol=1e-12)
        assert np.isnan(sim.human_positions[j]).all() == (t < 12.0)
        assert not (np.isnan(sim.human_positions[j, 0]) and sim.visible_mask()[j])
        sim.step(np.array([0.0, 0.0]) if k % 2 else np.array([0.7, 0.3]))  # unaware: the robot changes nothing


def test_unaware_replay_ignores_the_robot_and_reactive_replay_deviates_then_returns(tmp_path):
    tracks = {1: (0, [(0.4 * k, 6.0) for k in range(60)]), 3: (0, [(0.0, 0.0)] * 2), 4: (0, [(24.0, 12.0)] * 2)}
    path = write_recording(tmp_path / "walk.txt", tracks)
    common = {"robot": {"start": [-2.0, 0.8], "goal": [9.0, -4.0]}}
    runs = {}
    for reactive in (False, True):
        s = scenario_from_dict(
            {
                **common,
                "crowd": {"model": "replay", "file": str(path), "reactive": reactive, "replay": {"start_time": 0.0}},
            }
        )
        sim = CrowdSim(s, seed=0, episode=0)
        j = list(sim._replay.ids).index(1)
        dev = []
        for k in range(90):
            rec_pos, _ = sim._replay.state(k)
            dev.append(np.linalg.norm(sim.human_positions[j] - rec_pos[j]))
            if sim.outcome is None:
                sim.step(np.zeros(2))  # the robot stands in the human's way
            else:
                break
        assert sim.outcome != "collision"
        runs[reactive] = np.array(dev)
    assert runs[False].max() == 0.0
    dev = runs[True]
    assert dev[:10].max() == 0.0  # far from the robot: the recording exactly
    assert dev.max() > 0.1  # it steps aside near the robot
    assert dev[-1] < 0.1 * dev.max()  # and returns to its recorded path


# ---------------------------------------------------------------------- the true future (oracle)
def test_true_future_of_an_unaware_crowd_is_the_simulators_real_future():
    sim = CrowdSim(builtin_scenario("free-unaware"), seed=4, episode=2)
    future, present = sim.true_future(12)
    rng = np.random.default_rng(0)
    for s in range(1, 13):
        sim.step(rng.uniform(-1, 1, 2))  # whatever the robot does
        np.testing.assert_array_equal(future[:, s], sim.human_positions)
    assert present.all()


def test_true_future_of_a_replay_is_the_recording(tmp_path):
    sim = CrowdSim(replay_scenario(crossing_scene(tmp_path)), seed=1, episode=0)
    future, present = sim.true_future(10)
    for s in range(1, 11):
        sim.step(np.zeros(2))
        np.testing.assert_array_equal(future[:, s], sim.human_positions)
        np.testing.assert_array_equal(present[:, s], ~np.isnan(sim.human_positions[:, 0]))


def test_true_future_is_refused_for_orca_crowds():
    pytest.importorskip("pyrvo")
    s = builtin_scenario("free-unaware")
    s = s.replace(crowd=s.crowd.__class__(**{**s.crowd.__dict__, "model": "orca"}))
    with pytest.raises(SimulationError, match="ORCA"):
        CrowdSim(s, seed=0, episode=0).true_future(3)


def test_an_episodes_own_scenario_reproduces_it(tmp_path):
    s = replay_scenario(crossing_scene(tmp_path))
    a = CrowdSim(s, seed=2, episode=5)
    b = CrowdSim(a.scenario, seed=9, episode=0)  # everything given: nothing is drawn
    assert a.scenario.crowd.replay.robot_layout == "given" and b.scenario == a.scenario
    np.testing.assert_array_equal(a.robot_position, b.robot_position)
    np.testing.assert_array_equal(a._replay.positions, b._replay.positions)
