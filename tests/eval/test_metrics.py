"""Every per-episode metric on hand-built traces, against answers computed by hand."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from lrmpc.eval import metrics
from lrmpc.eval.episode import EpisodeTrace
from lrmpc.eval.metrics import DECISION_TIME_FIELDS, RECORD_KEY, episode_record, time_to_collision
from lrmpc.sim.geometry import swept_min_distance
from lrmpc.sim.scenario import builtin_scenario


def make_trace(
    robot,
    humans=None,
    *,
    dt=1.0,
    robot_vel=None,
    human_vel=None,
    human_radii=None,
    robot_radius=0.3,
    goal=None,
    outcome="success",
    collision_kind=None,
    obstacles=(),
    decision_ms=None,
    fallbacks=None,
    scenario="free-aware",
    method="test",
    seed=3,
    episode=7,
) -> EpisodeTrace:
    """An :class:`EpisodeTrace` from hand-written arrays.

    ``robot`` ``(T+1, 2)`` positions; ``humans`` ``(T+1, N, 2)`` (default: none). Robot velocities
    default to backward differences with ``v_0 = 0``, human velocities to zero, human radii to 0.2,
    the goal to the last robot position. ``obstacles`` is a sequence of ``((x, y), r)``.
    """
    robot = np.asarray(robot, float)
    n_inst = len(robot)
    humans = np.zeros((n_inst, 0, 2)) if humans is None else np.asarray(humans, float)
    n = humans.shape[1]
    if robot_vel is None:
        robot_vel = np.vstack([np.zeros((1, 2)), np.diff(robot, axis=0) / dt])
    human_vel = np.zeros_like(humans) if human_vel is None else np.asarray(human_vel, float)
    radii = np.full(n, 0.2) if human_radii is None else np.asarray(human_radii, float)
    rel = humans - robot[:, None, :]
    min_step = swept_min_distance(rel[:-1], rel[1:]).min(axis=1) if n else np.full(n_inst - 1, np.inf)
    return EpisodeTrace(
        scenario=builtin_scenario(scenario),
        method=method,
        seed=seed,
        episode=episode,
        outcome=outcome,
        collision_kind=collision_kind,
        dt=dt,
        robot_radius=robot_radius,
        human_radii=radii,
        robot_goal=np.asarray(robot[-1] if goal is None else goal, float),
        robot_positions=robot,
        robot_velocities=np.asarray(robot_vel, float),
        human_positions=humans,
        human_velocities=human_vel,
        visible=np.ones((n_inst, n), bool),
        decision_ms=np.ones(n_inst - 1) if decision_ms is None else np.asarray(decision_ms, float),
        fallbacks=np.zeros(n_inst - 1, bool) if fallbacks is None else np.asarray(fallbacks, bool),
        min_step_distance=min_step,
        obstacle_centers=np.array([c for c, _ in obstacles], float).reshape(-1, 2),
        obstacle_radii=np.array([r for _, r in obstacles], float),
    )


def zone_trace() -> EpisodeTrace:
    """Robot (r=0.3) parked at the origin for 4 steps; humans of radius 0.2 (so surface = centre - 0.5).

    A walks in along the x axis and out again: centre 5, 2, 0.8, 2, 5 -> surface 4.5, 1.5, 0.3, 1.5, 4.5
    (post-step instants: social, intimate, social, public): it enters the intimate zone once.
    B never comes closer than 4 m: surface 9.5, 4.0, 4.1, 8.1, 8.5 (post-step: public, public, -, -).
    C starts in the personal zone at t=0 (surface 0.5) and is far away afterwards: t=0 does not count.
    """
    xs_a = [5.0, 2.0, 0.8, 2.0, 5.0]
    ys_b = [10.0, 4.5, 4.6, 8.6, 9.0]
    xs_c = [-1.0, -20.0, -20.0, -20.0, -20.0]
    humans = np.array([[[xa, 0.0], [0.0, yb], [xc, 0.0]] for xa, yb, xc in zip(xs_a, ys_b, xs_c, strict=True)])
    return make_trace(np.zeros((5, 2)), humans, goal=(10.0, 0.0), outcome="timeout")


def test_zones_by_hand():
    rec = episode_record(zone_trace())
    assert rec["n_humans"] == 3
    assert rec["zone_intimate_entered"] == 1  # A only
    assert rec["zone_personal_entered"] == 0  # C was personal only at t=0
    assert rec["zone_social_entered"] == 1  # A
    assert rec["zone_public_entered"] == 2  # A (last instant) and B
    assert rec["zone_intimate_time"] == pytest.approx(1 / 4)
    assert rec["zone_personal_time"] == pytest.approx(0.0)
    assert rec["zone_social_time"] == pytest.approx(2 / 4)
    assert rec["zone_public_time"] == pytest.approx(1 / 4 + 2 / 4)


def test_zone_boundaries_are_half_open_and_overlap_is_intimate():
    surface = np.array([-0.1, 0.0, 0.449, 0.45, 1.19, 1.2, 3.59, 3.6, 7.59, 7.6, 100.0])
    masks = metrics.zone_masks(surface)
    names = [next((z for z, m in masks.items() if m[i]), None) for i in range(len(surface))]
    assert names == [
        "intimate",
        "intimate",
        "intimate",
        "personal",
        "personal",
        "social",
        "social",
        "public",
        "public",
        None,
        None,
    ]


def test_human_never_closer_than_4m_only_public():
    trace = zone_trace()
    only_b = make_trace(trace.robot_positions, trace.human_positions[:, 1:2], goal=(10.0, 0.0))
    rec = episode_record(only_b)
    assert [rec[f"zone_{z}_entered"] for z in metrics.ZONE_NAMES] == [0, 0, 0, 1]
    assert rec["zone_public_time"] == pytest.approx(0.5)
    assert rec["min_distance_m"] == pytest.approx(4.0)


def test_min_distance_uses_swept_minimum():
    # A human crosses from (-3, 1) to (3, 1) in one step: sampled centre distance sqrt(10), swept 1.0.
    humans = np.array([[[-3.0, 1.0]], [[3.0, 1.0]]])
    rec = episode_record(make_trace(np.zeros((2, 2)), humans))
    assert rec["min_distance_m"] == pytest.approx(1.0 - 0.5)
    assert episode_record(zone_trace())["min_distance_m"] == pytest.approx(0.3)  # A at centre 0.8


def test_discomfort_frequency_counts_swept_close_steps():
    # robot still at the origin (radius 0.3), a human (radius 0.2) passing at x = 0.65 then 0.9:
    # surface distances 0.15 (< 0.2) in steps 1-2, 0.4 in step 3; the swept step 1 starts at 1.0 m away
    robot = np.zeros((4, 2))
    human = np.array([[[0.65, 1.0]], [[0.65, 0.0]], [[0.65, -1.0]], [[0.9, -1.0]]])
    trace = make_trace(robot, human)
    # step 1: the closest approach is at the end (0.65 m centre, 0.15 surface) -> discomfort; step 2: the
    # same at its start; step 3: from (0.65, -1) to (0.9, -1), surface >= 1.2 - 0.5
    assert episode_record(trace)["discomfort_frequency"] == pytest.approx(2 / 3)
    assert metrics.discomfort_frequency(make_trace(robot)) == 0.0


def test_head_on_ttc_by_hand():
    # Robot (0,0)->(1,0)->(2,0) at +1 m/s, human (10,0)->(9,0)->(8,0) at -1 m/s, radii 0.3 + 0.3.
    # At k=1 the gap is 8 - 0.6 = 7.4 m closing at 2 m/s: 3.7 s; at k=2 (6 - 0.6) / 2 = 2.7 s.
    robot = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    humans = np.array([[[10.0, 0.0]], [[9.0, 0.0]], [[8.0, 0.0]]])
    hv = np.array([[[0.0, 0.0]], [[-1.0, 0.0]], [[-1.0, 0.0]]])
    trace = make_trace(robot, humans, human_vel=hv, human_radii=[0.3], goal=(20.0, 0.0), outcome="timeout")
    assert episode_record(trace)["min_ttc_s"] == pytest.approx(2.7)


def test_time_to_collision_cases():
    # approaching along the diagonal at 1 m/s from centre distance 5 with radius sum 1: 4 s
    assert time_to_collision([3.0, 4.0], [-0.6, -0.8], 1.0) == pytest.approx(4.0)
    assert time_to_collision([10.0, 1.0], [-1.0, 0.0], 0.6) == math.inf  # passes 1 m off, never touches
    assert time_to_collision([10.0, 0.0], [1.0, 0.0], 0.6) == math.inf  # moving apart
    assert time_to_collision([10.0, 0.0], [0.0, 0.0], 0.6) == math.inf  # no relative motion
    assert time_to_collision([0.5, 0.0], [1.0, 0.0], 0.6) == 0.0  # already overlapping
    # grazing offset 0.5 < 0.6: hits when x = sqrt(0.36 - 0.25) from 10 at 2 m/s
    assert time_to_collision([10.0, 0.5], [-2.0, 0.0], 0.6) == pytest.approx((10 - math.sqrt(0.11)) / 2)


def test_ttc_none_without_relative_motion():
    assert episode_record(zone_trace())["min_ttc_s"] is None
    assert episode_record(make_trace(np.zeros((3, 2))))["min_ttc_s"] is None  # no humans


def test_acceleration_and_jerk_of_known_profile():
    # v = 0, .5, 1, 1, 1, .5 m/s along x with dt = 0.5: a = 1, 1, 0, 0, -1; j = 0, -2, 0, -2.
    v = np.array([0.0, 0.5, 1.0, 1.0, 1.0, 0.5])
    x = np.concatenate([[0.0], np.cumsum(v[1:] * 0.5)])
    robot = np.stack([x, np.zeros_like(x)], axis=1)
    rec = episode_record(make_trace(robot, dt=0.5))
    assert rec["accel_mean_mps2"] == pytest.approx(3 / 5)
    assert rec["accel_max_mps2"] == pytest.approx(1.0)
    assert rec["jerk_mean_mps3"] == pytest.approx(4 / 4)
    assert rec["jerk_max_mps3"] == pytest.approx(2.0)
    assert rec["path_length_m"] == pytest.approx(2.0)
    assert rec["time_s"] == pytest.approx(2.5)
    assert rec["stalled_time_s"] == 0.0


def test_jerk_undefined_for_one_step():
    rec = episode_record(make_trace([[0.0, 0.0], [1.0, 0.0]]))
    assert rec["accel_mean_mps2"] == pytest.approx(1.0) and rec["jerk_mean_mps3"] is None


def test_stalled_time():
    # speeds after each step: 0.05, 0.0, 0.5, 0.099 with dt = 0.25 -> 3 stalled instants (threshold 0.1)
    v = np.array([[0.0, 0.0], [0.05, 0.0], [0.0, 0.0], [0.0, 0.5], [0.099, 0.0]])
    robot = np.cumsum(v * 0.25, axis=0)
    rec = episode_record(make_trace(robot, dt=0.25, robot_vel=v))
    assert metrics.STALL_SPEED_MPS == 0.1
    assert rec["stalled_time_s"] == pytest.approx(3 * 0.25)


def test_failure_to_progress():
    w = int(round(metrics.PROGRESS_WINDOW_S / 1.0))
    parked = make_trace(np.zeros((w + 1, 2)), goal=(50.0, 0.0), outcome="timeout")
    assert episode_record(parked)["failure_to_progress"] == 1
    short = make_trace(np.zeros((w, 2)), goal=(50.0, 0.0), outcome="timeout")  # shorter than one window
    assert episode_record(short)["failure_to_progress"] == 0
    steady = np.stack([np.arange(2 * w + 1) * 0.1, np.zeros(2 * w + 1)], axis=1)  # 0.1 m/s: 1 m per window
    assert episode_record(make_trace(steady, goal=(50.0, 0.0)))["failure_to_progress"] == 0
    slow = steady * 0.4  # 0.04 m/s: 0.4 m per window < 0.5 m
    assert episode_record(make_trace(slow, goal=(50.0, 0.0)))["failure_to_progress"] == 1


def test_path_efficiency_and_spl():
    # goal (6.3, 0) with tolerance 0.3 -> l = 6.0; path (0,0)->(3,4)->(6,0) has length 10
    robot = [[0.0, 0.0], [3.0, 4.0], [6.0, 0.0]]
    rec = episode_record(make_trace(robot, goal=(6.3, 0.0)))
    assert rec["shortest_path_m"] == pytest.approx(6.0)
    assert rec["path_length_m"] == pytest.approx(10.0)
    assert rec["path_efficiency"] == pytest.approx(0.6)
    assert rec["spl"] == pytest.approx(0.6)
    failed = episode_record(make_trace(robot, goal=(6.3, 0.0), outcome="timeout"))
    assert failed["path_efficiency"] is None and failed["spl"] == 0.0


def test_shortest_path_around_an_obstacle():
    # start (-5,0), goal (5,0), obstacle radius 0.7 at the origin, inflated by 0.3 -> R = 1:
    # two tangents of sqrt(25 - 1) and an arc of pi - 2 acos(1/5); minus the 0.3 goal tolerance.
    robot = [[-5.0, 0.0], [5.0, 0.0]]
    on_line = make_trace(robot, obstacles=[((0.0, 0.0), 0.7)])
    expected = 2 * math.sqrt(24) + (math.pi - 2 * math.acos(0.2)) - 0.3
    assert expected == pytest.approx(9.900675, abs=1e-6)
    assert metrics.shortest_path_length(on_line) == pytest.approx(expected)
    off_line = make_trace(robot, obstacles=[((0.0, 5.0), 0.7)])
    assert metrics.shortest_path_length(off_line) == pytest.approx(10.0 - 0.3)


def test_collisions_decisions_fallbacks_and_identity():
    trace = make_trace(
        np.zeros((6, 2)),
        outcome="collision",
        collision_kind="human",
        decision_ms=[1.0, 2.0, 3.0, 4.0, 100.0],
        fallbacks=[0, 1, 0, 1, 1],
    )
    rec = episode_record(trace)
    assert (rec["collision_human"], rec["collision_obstacle"]) == (1, 0)
    assert rec["decision_ms_median"] == pytest.approx(3.0)
    assert rec["decision_ms_p95"] == pytest.approx(4.0 + 0.8 * 96.0)  # linear interpolation at index 3.8
    assert rec["decision_ms_max"] == pytest.approx(100.0)
    assert rec["n_fallbacks"] == 3
    assert {k: rec[k] for k in ("method", "scenario", "episode", "seed", "outcome", "collision_kind")} == {
        "method": "test",
        "scenario": "free-aware",
        "episode": 7,
        "seed": 3,
        "outcome": "collision",
        "collision_kind": "human",
    }
    obstacle = episode_record(make_trace(np.zeros((2, 2)), outcome="collision", collision_kind="obstacle"))
    assert (obstacle["collision_human"], obstacle["collision_obstacle"]) == (0, 1)


def test_fallbacks_are_counted_by_kind_of_reason():
    trace = make_trace(np.zeros((6, 2)), fallbacks=[1, 1, 1, 1, 0])
    trace.fallback_reasons = ["filter-aleatoric", "mpc-brake", "filter-epistemic", "planner", None]
    rec = episode_record(trace)
    assert (rec["n_fallbacks"], rec["n_fallbacks_filter"], rec["n_fallbacks_mpc"]) == (4, 2, 1)


def test_collision_warning_counts_the_decisions_that_sensed_the_human_hit():
    """A walker closes in 0.6 m per 0.25 s step and hits the standing robot in the last step (T = 5);
    another human stands 4 m away, always sensed. Sensed from instant 0 (3 m away): the decisions at
    0..4 saw it, 1.25 s, warned. Sensed from instant 2 (it appeared 1.8 m away, inside the 5 m sensor
    less 1 m): 0.75 s, but it popped in: unwarned. Only at instant 4: 0.25 s, unwarned; never: 0 s,
    unwarned."""
    walker = np.array([[3.0 - 0.6 * k, 0.0] for k in range(6)])
    stander = np.tile([0.0, 4.0], (6, 1))
    for first_seen, warning, unwarned in ((0, 1.25, 0), (2, 0.75, 1), (4, 0.25, 1), (6, 0.0, 1)):
        trace = make_trace(
            np.zeros((6, 2)), np.stack([stander, walker], axis=1), dt=0.25, outcome="collision", collision_kind="human"
        )
        trace.visible[:, 1] = np.arange(6) >= first_seen
        rec = episode_record(trace)
        assert rec["collision_warning_s"] == pytest.approx(warning)
        assert rec["collision_unwarned"] == unwarned
    for outcome, kind in (("success", None), ("collision", "obstacle")):
        rec = episode_record(
            make_trace(np.zeros((3, 2)), np.zeros((3, 1, 2)) + 5, outcome=outcome, collision_kind=kind)
        )
        assert rec["collision_warning_s"] is None and rec["collision_unwarned"] == 0


def test_pop_ins_count_the_humans_first_sensed_well_inside_the_sensor():
    """Robot parked at the origin, 5 m sensor (pop-in: first sensed at an instant k >= 1 closer than
    5 m less max(1 m, the distance closed in that step)), dt 0.25, T = 4. Distances by hand: A 4.5 m
    from instant 0 (sensed at 0: no); B walks in 6.0, 5.2, 4.4, ... (first sensed at 2, 4.4 m: no);
    C absent (NaN) until instant 3, then 2 m away (yes); D 7 m away (never sensed: no); E runs in,
    5.3 then 3.9 m (first sensed 1.1 m inside, but it closed 1.4 m in that step: no); F absent until
    2, then 4.2 m (no); G present at 4.5 m but not sensed (say, hidden) at instant 1, sensed at 3.5 m
    at instant 2 (it closed 1.0 m, and 3.5 < 5 - 1: yes). A robot that drives 1 m per step along +x
    towards a standing human 6.5 m ahead senses it first at instant 2, 4.5 m away (no)."""
    nan = np.nan
    xs = {
        "A": [4.5] * 5,
        "B": [6.0, 5.2, 4.4, 3.6, 2.8],
        "C": [nan, nan, nan, 2.0, 2.0],
        "D": [7.0] * 5,
        "E": [5.3, 3.9, 3.9, 3.9, 3.9],
        "F": [nan, nan, 4.2, 4.2, 4.2],
        "G": [nan, 4.5, 3.5, 3.5, 3.5],
    }
    humans = np.stack([np.stack([np.array(x), np.zeros(5)], axis=1) for x in xs.values()], axis=1)
    trace = make_trace(np.zeros((5, 2)), humans, dt=0.25)
    gap = humans - trace.robot_positions[:, None]
    trace.visible[:] = np.hypot(gap[..., 0], gap[..., 1]) <= trace.scenario.robot.sensing_range  # NaN: False
    trace.visible[1, 6] = False  # G, hidden while present
    np.testing.assert_array_equal(metrics.popped_in(trace), [False, False, True, False, False, False, True])
    assert episode_record(trace)["pop_ins"] == 2
    robot = np.stack([np.arange(5.0), np.zeros(5)], axis=1)
    moving = make_trace(robot, np.tile([[[6.5, 0.0]]], (5, 1, 1)), dt=0.25)
    moving.visible[:] = np.abs(6.5 - robot[:, :1]) <= 5.0
    assert moving.visible[:, 0].tolist() == [False, False, True, True, True]
    assert episode_record(moving)["pop_ins"] == 0


def test_record_is_flat_json_without_nan():
    for trace in (zone_trace(), make_trace(np.zeros((3, 2)))):
        rec = episode_record(trace)
        json.dumps(rec, allow_nan=False)
        assert all(v is None or type(v) in (int, float, str) for v in rec.values())
        assert set(RECORD_KEY) | set(DECISION_TIME_FIELDS) <= set(rec)
        required = {
            "method",
            "scenario",
            "episode",
            "seed",
            "outcome",
            "collision_kind",
            "time_s",
            "path_length_m",
            "n_humans",
            "min_distance_m",
            "n_fallbacks",
            "pop_ins",
        }
        assert required <= set(rec)
        assert {f"zone_{z}_{s}" for z in metrics.ZONE_NAMES for s in ("entered", "time")} <= set(rec)
    empty = episode_record(make_trace(np.zeros((3, 2))))
    assert empty["n_humans"] == 0 and empty["min_distance_m"] is None and empty["zone_public_time"] == 0.0


def test_fallbacks_are_counted_by_the_planners_reason():
    import dataclasses

    robot = [[float(k), 0.0] for k in range(7)]
    reasons = [None, "mpc-shifted", "filter-epistemic", "mpc-brake", "guard-nonfinite", "filter-aleatoric"]
    trace = make_trace(robot, fallbacks=[r is not None for r in reasons])
    trace = dataclasses.replace(trace, fallback_reasons=reasons)
    rec = episode_record(trace)
    assert (rec["n_fallbacks"], rec["n_fallbacks_mpc"], rec["n_fallbacks_filter"]) == (5, 2, 2)
