"""Walk-in replay (``crowd.replay.entry``): hand-built recordings against hand-computed positions,
paired episodes under both rules, and no pop-ins in the shared ETH/UCY scenes."""

import os
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from lrmpc.eval.episode import run_episode
from lrmpc.eval.metrics import episode_record, popped_in
from lrmpc.planning.base import Action
from lrmpc.sim.humans.replay import load_recording, start_positions
from lrmpc.sim.humans.walk_in import end_velocity
from lrmpc.sim.scenario import ScenarioError, scenario_from_dict
from lrmpc.sim.simulator import CrowdSim

SCENES = ("biwi_eth", "biwi_hotel", "crowds_zara01", "crowds_zara02", "students001")


def write_recording(path, tracks):
    """``tracks``: {ped_id: (first_frame_index, [(x, y), ...])} as ``frame ped x y`` rows (10 ids, 0.4 s apart)."""
    rows = sorted((10 * (f + k), pid, x, y) for pid, (f, pts) in tracks.items() for k, (x, y) in enumerate(pts))
    path.write_text("".join(f"{f}\t{p}\t{x:.4f}\t{y:.4f}\n" for f, p, x, y in rows))
    return path


#: corner markers: the extent is x 0..20, y 0..12 (offset (-10, -6)), the recording 80 s long
MARKERS = {90: (0, [(0.0, 0.0)] * 2), 91: (198, [(20.0, 12.0)] * 2)}


def scene(
    tmp_path, entry, tracks, *, start=(-8.0, -4.0), goal=(8.0, -4.0), start_time=10.0, obstacles=(), markers=MARKERS
):
    path = write_recording(tmp_path / "scene.txt", {**markers, **tracks})
    replay = {"entry": entry, **({} if start_time is None else {"start_time": start_time})}
    return scenario_from_dict(
        {
            "name": "scene",
            "robot": {"start": list(start), "goal": list(goal)},
            "obstacles": [{"center": list(c), "radius": r} for c, r in obstacles],
            "crowd": {"model": "replay", "file": str(path), "replay": replay},
        }
    )


def grid_of(sim):
    return sim.scenario.crowd.replay.start_time + sim.dt * np.arange(len(sim._replay.positions))


def track(sim, pid):
    j = list(sim._replay.ids).index(pid)
    return sim._replay.positions[:, j], sim._replay.velocities[:, j]


def test_end_velocity_is_theil_sen_over_five_samples():
    t = 0.4 * np.arange(8)
    p = np.stack([2.0 + 1.3 * t, 1.0 - 0.6 * t], axis=1)
    np.testing.assert_allclose(end_velocity(t, p, "first"), [1.3, -0.6], atol=1e-12)
    bent = p.copy()
    bent[2] += (0.5, -0.7)  # one misplaced sample among the first five: 6 of the 10 slopes are exact
    np.testing.assert_allclose(end_velocity(t, bent, "first"), [1.3, -0.6], atol=1e-12)
    turned = np.vstack([p[:3], p[2] + np.outer(t[1:6], [0.0, 1.0])])  # the last five walk along +y
    np.testing.assert_allclose(end_velocity(t, turned, "last"), [0.0, 1.0], atol=1e-12)
    np.testing.assert_array_equal(end_velocity(t[:1], p[:1], "first"), [0.0, 0.0])


def test_a_track_cut_mid_scene_walks_in_and_out_on_hand_computed_positions(tmp_path):
    """Pedestrian 1 is recorded from 20 s to 27.6 s: along +x at 1 m/s from (10, 6) for 10 frames,
    then along +y at 1 m/s to (13.6, 10). Walk-in: before 20 s at (10 + (t - 20), 6), after 27.6 s
    at (13.6, 10 + (t - 27.6)), minus the offset (10, 6); it leaves the arena (y > 6) at 31.6 s."""
    walk = [(10.0 + 0.4 * k, 6.0) for k in range(10)] + [(13.6, 6.4 + 0.4 * k) for k in range(10)]
    sim = CrowdSim(scene(tmp_path, "walk-in", {1: (50, walk)}), seed=0, episode=0)
    t = grid_of(sim)
    pos, vel = track(sim, 1)
    before, after = t < 20.0, t > 27.6 + 1e-9
    np.testing.assert_allclose(pos[before], np.stack([t[before] - 20.0, np.zeros(before.sum())], axis=1), atol=1e-9)
    np.testing.assert_allclose(vel[before], np.tile([1.0, 0.0], (before.sum(), 1)), atol=1e-9)
    np.testing.assert_allclose(pos[after], np.stack([np.full(after.sum(), 3.6), t[after] - 23.6], axis=1), atol=1e-9)
    np.testing.assert_allclose(vel[after], np.tile([0.0, 1.0], (after.sum(), 1)), atol=1e-9)
    assert pos[0].tolist() == pytest.approx([-10.0, 0.0]) and pos[-1, 1] > sim.scenario.bounds[3]
    assert sim._replay.present.all()
    recorded = CrowdSim(scene(tmp_path, "as-recorded", {1: (50, walk)}), seed=0, episode=0)
    pos_r, _ = track(recorded, 1)
    inside = ~before & ~after
    np.testing.assert_array_equal(pos_r[inside], pos[inside])  # the recording itself is unchanged
    assert np.isnan(pos_r[before | after]).all()


def test_a_standing_track_is_present_from_the_start_at_its_first_position(tmp_path):
    """Pedestrian 2 shuffles at 0.1 m/s (below 0.2) from (5, 3) between 24 and 25.6 s; pedestrian 3
    has one sample (6, 9) at 30 s: both stand at their ends for the whole episode."""
    tracks = {2: (60, [(5.0 + 0.04 * k, 3.0) for k in range(5)]), 3: (75, [(6.0, 9.0)])}
    sim = CrowdSim(scene(tmp_path, "walk-in", tracks), seed=0, episode=0)
    t = grid_of(sim)
    pos, vel = track(sim, 2)
    np.testing.assert_allclose(pos[t < 24.0], np.tile([-5.0, -3.0], ((t < 24.0).sum(), 1)), atol=1e-12)
    np.testing.assert_allclose(pos[t > 25.6 + 1e-9], np.tile([-4.84, -3.0], ((t > 25.6 + 1e-9).sum(), 1)), atol=1e-9)
    assert (vel[(t < 24.0) | (t > 25.6 + 1e-9)] == 0.0).all()
    pos3, vel3 = track(sim, 3)
    np.testing.assert_allclose(pos3, np.tile([-4.0, 3.0], (len(t), 1)), atol=1e-12)
    assert (vel3 == 0.0).all()


@pytest.mark.parametrize("aim_y", [6.0, 6.8])  # through the obstacle's centre, and off it
def test_the_extension_slides_around_a_static_obstacle(tmp_path, aim_y):
    """Pedestrian 1 is recorded from 20 s walking +x at 1 m/s from (10, aim_y); its backward
    extension meets a 1 m obstacle centred at (4, 6) (0 in the simulator's frame), 1.3 m inflated
    by the human's radius. It stays outside, never steps more than 1 m/s x dt, and once past it
    walks straight at (1, 0) again; the obstacle over pedestrian 2's first position is ignored."""
    walk = [(10.0 + 0.4 * k, aim_y) for k in range(10)]
    inside = [(4.2 + 0.4 * k, 6.0) for k in range(10)]  # starts inside the obstacle
    s = scene(tmp_path, "walk-in", {1: (50, walk), 2: (50, inside)}, obstacles=[((-6.0, 0.0), 1.0)])
    sim = CrowdSim(s, seed=0, episode=0)
    t = grid_of(sim)
    pos, vel = track(sim, 1)
    before = np.flatnonzero(t < 20.0)
    ext = pos[before]
    assert (np.hypot(ext[:, 0] + 6.0, ext[:, 1]) >= 1.3 - 1e-9).all()
    steps = np.hypot(*np.diff(np.vstack([ext, pos[before[-1] + 1]]), axis=0).T)
    assert (steps <= 0.25 + 1e-9).all()
    assert ext[0, 0] < -6.0 - 1.3  # it got past the obstacle
    far = ext[:, 0] < -6.0 - 1.3 - 0.25
    np.testing.assert_allclose(vel[before][far], np.tile([1.0, 0.0], (far.sum(), 1)), atol=1e-9)
    pos2, _ = track(sim, 2)
    np.testing.assert_allclose(pos2[t < 20.0], np.stack([t[t < 20.0] - 25.8, np.zeros((t < 20.0).sum())], 1), atol=1e-9)
    # the draw's clearance test reads the same start positions, from only the steps it needs
    rec = load_recording(s.crowd.file)
    at_start = start_positions(rec, sim.scenario, 10.0, sim.scenario.max_steps, sim.scenario.crowd.replay.offset)
    np.testing.assert_array_equal(at_start, sim._replay.positions[0])


def test_start_goal_and_start_time_are_drawn_the_same_under_both_rules(tmp_path):
    """In a 160 s recording a pedestrian stands at the robot's given start (-8, -4) from 30 to 40 s.
    Walk-in has it there from the start of every episode whose 48 s window reaches 30 s (start time
    <= 40 s); as recorded only for start times in [30, 40]. The draw rejects both, under both rules:
    every start time lies in (40, 160 - 48] and is the same. Sampled layouts are paired too."""
    stand = {5: (75, [(2.0, 2.0)] * 26)}
    long = {90: (0, [(0.0, 0.0)] * 2), 91: (398, [(20.0, 12.0)] * 2)}
    drawn = {}
    for entry in ("walk-in", "as-recorded"):
        s = scene(tmp_path, entry, stand, start_time=None, markers=long)
        drawn[entry] = [CrowdSim(s, seed=4, episode=k).scenario.crowd.replay.start_time for k in range(8)]
    assert drawn["walk-in"] == drawn["as-recorded"]
    assert all(40.0 < t0 <= 159.6 - 48.0 for t0 in drawn["walk-in"]), drawn
    walk = {1: (50, [(10.0 + 0.4 * k, 6.0) for k in range(10)]), **stand}
    sampled = {}
    for entry in ("walk-in", "as-recorded"):
        path = write_recording(tmp_path / "sampled.txt", {**MARKERS, **walk})
        s = scenario_from_dict(
            {"name": "s", "crowd": {"model": "replay", "file": str(path), "replay": {"entry": entry}}}
        )
        sims = [CrowdSim(s, seed=2, episode=k) for k in range(6)]
        sampled[entry] = [(x.robot_position.tolist(), x.robot_goal.tolist(), x.scenario.time_limit) for x in sims]
        sampled[entry] += [x.scenario.crowd.replay.start_time for x in sims]
    assert sampled["walk-in"] == sampled["as-recorded"]


def test_an_unknown_entry_rule_is_refused(tmp_path):
    with pytest.raises(ScenarioError, match="crowd.replay.entry must be 'walk-in' or 'as-recorded', got 'walk'"):
        scene(tmp_path, "walk", {})


class StraightToGoal:
    """Full speed at the goal whatever is in the way."""

    name = "straight"

    def reset(self, *, seed=None):
        pass

    def act(self, obs, explain=False):
        gap = obs.robot.goal - obs.robot.position
        d = float(np.hypot(*gap))
        return Action(gap / d * min(obs.robot.v_max, d / obs.dt) if d > 0 else np.zeros(2))


def test_a_pedestrian_cut_next_to_the_robot_pops_in_only_as_recorded(tmp_path):
    """The robot drives from (-8, -4) to (8, -4); pedestrian 1's track begins 2 m beside the
    robot's path at 14 s (4 s in) and walks away from it (+y): as recorded it pops in (one
    pedestrian, 2 m away); walked in it was sensed from the start, walking up from below."""
    walk = [(6.0, 4.0 + 0.4 * k) for k in range(20)]  # (-4, -2) in the simulator's frame, +y at 1 m/s
    pops = {}
    for entry in ("as-recorded", "walk-in"):
        trace = run_episode(StraightToGoal(), scene(tmp_path, entry, {1: (35, walk)}), seed=0, episode=0)
        pops[entry] = episode_record(trace)["pop_ins"]
    assert pops == {"as-recorded": 1, "walk-in": 0}


def _shared_scenes() -> Path | None:
    """The shared ETH/UCY folder: ``LRMPC_ETH_UCY`` or ``shared/data/eth-ucy`` next to the repository."""
    folder = Path(os.environ.get("LRMPC_ETH_UCY", Path(__file__).resolve().parents[3] / "shared/data/eth-ucy"))
    return folder if all((folder / f"{s}.txt").is_file() for s in SCENES) else None


@pytest.mark.skipif(_shared_scenes() is None, reason="the shared ETH/UCY recordings are not next to the repository")
@pytest.mark.parametrize("name", SCENES)
def test_walk_in_leaves_no_pop_ins_in_the_shared_scenes(name):
    """Four episodes of training seed 7 per scene, the robot standing or driving at full speed
    straight along its chord (collisions ignored): nobody is first sensed inside the sensor less
    1 m with walk-in; as recorded, pedestrians do pop in (the check can fail)."""
    counts = {}
    for entry in ("walk-in", "as-recorded"):
        s = scenario_from_dict(
            {
                "name": name,
                "crowd": {"model": "replay", "file": str(_shared_scenes() / f"{name}.txt"), "replay": {"entry": entry}},
            }
        )
        counts[entry] = 0
        for k in range(4):
            sim = CrowdSim(s, seed=7, episode=k)
            humans = sim._replay.positions[: sim.scenario.max_steps + 1]
            start, goal = sim.robot_position, sim.robot_goal
            along = np.minimum(np.arange(len(humans)) * sim.dt * sim.scenario.robot.v_max, np.hypot(*(goal - start)))
            for robot in (np.tile(start, (len(humans), 1)), start + along[:, None] * (goal - start) / along[-1]):
                gap = humans - robot[:, None]
                visible = np.hypot(gap[..., 0], gap[..., 1]) <= sim.scenario.robot.sensing_range
                trace = SimpleNamespace(
                    visible=visible, human_positions=humans, robot_positions=robot, scenario=sim.scenario
                )
                counts[entry] += int(popped_in(trace).sum())
    assert counts["walk-in"] == 0
    if name != "crowds_zara01":  # its tracks begin at the scene's edges
        assert counts["as-recorded"] > 0
