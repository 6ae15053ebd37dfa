"""The batched rollout kernel against stepping :meth:`CrowdSim.clone` copies one by one."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lrmpc.sim.batch import rollout_batch, tracking_command
from lrmpc.sim.scenario import builtin_scenario
from lrmpc.sim.simulator import CrowdSim


def _reference(sim, target, guide, switch, n_steps, goals=None, v_pref=None, intimate=0.45, personal=1.2, approach=0.0):
    """One rollout with the simulator itself: clone, track ``target`` (approaching it over ``approach`` s) then ``guide``."""
    s = sim.clone()
    if goals is not None:
        s.human_goals = goals.copy()
        s.human_v_pref = v_pref.copy()
    r = s.scenario.robot
    cmin, n_int, n_pers, steps, tracking = np.inf, 0, 0, 0, True
    for t in range(n_steps):
        if tracking and (t >= switch or np.linalg.norm(target - s.robot_position) <= 0.05):
            tracking = False
        u = tracking_command(
            s.robot_position, target if tracking else guide, r.v_max, s.dt, approach if tracking else 0.0
        )
        p0 = s.robot_position.copy()
        res = s.step(u)
        steps += 1
        near = res.min_human_distance - s.human_radii[0] - r.radius if s.n_humans else np.inf
        o = np.linalg.norm(s.obstacles.centers - s.robot_position, axis=1) - s.obstacles.radii - r.radius
        cmin = min(cmin, near, o.min() if len(o) else np.inf)
        n_int += near < intimate
        n_pers += intimate <= near < personal
        assert np.allclose(s.robot_position, p0 + s.dt * u)
        if s.outcome in ("collision", "success"):
            break
    return s.outcome == "collision", cmin, n_int, n_pers, steps, s.outcome == "success", s.robot_position


def _busy_state(name, seed, episode, warmup):
    """A running episode whose humans never draw new goals (the kernel's humans keep theirs)."""
    sc = builtin_scenario(name)
    sim = CrowdSim(sc.replace(crowd=dataclasses.replace(sc.crowd, goal_tolerance=1e-9)), seed=seed, episode=episode)
    for _ in range(warmup):
        sim.step(tracking_command(sim.robot_position, sim.robot_goal, sim.scenario.robot.v_max, sim.dt))
        if sim.outcome:
            break
    assert sim.outcome is None
    return sim


@pytest.mark.parametrize(
    ("name", "approach"),
    [("free-unaware", 0.0), ("obstacle-unaware", 0.0), ("obstacle-aware", 0.0), ("free-unaware", 2.5)],
)
def test_batch_matches_cloned_simulators(name, approach):
    sim = _busy_state(name, seed=5, episode=0, warmup=8)
    if sim.n_humans == 0:
        pytest.skip("empty crowd")
    rng = np.random.default_rng(1)
    # half the targets at random, half onto humans (collisions and zone entries to compare)
    closest = np.argsort(np.linalg.norm(sim.human_positions - sim.robot_position, axis=1))[:3]
    pick = rng.choice(closest, 12)
    ahead = 0.5 * np.linalg.norm(sim.human_positions[pick] - sim.robot_position, axis=1, keepdims=True)
    near = sim.human_positions[pick] + ahead * sim.human_velocities[pick] + rng.normal(0, 0.3, size=(12, 2))
    targets = np.concatenate([sim.robot_position + rng.uniform(-4, 4, size=(12, 2)), near])
    guide = sim.robot_goal * 0.5 + sim.robot_position * 0.5
    n = sim.n_humans
    goals = sim.human_goals + rng.normal(0, 1.0, size=(24, n, 2))
    v_pref = sim.human_v_pref * rng.uniform(0.8, 1.2, size=(24, n))
    # humans keep their goals in the kernel: the reference disables redraws the same way
    out = rollout_batch(
        sim, targets, guide, switch_steps=10, n_steps=14, goals=goals, v_pref=v_pref, approach_time=approach
    )
    for b in range(len(targets)):
        ref = _reference(sim, targets[b], guide, 10, 14, goals[b], v_pref[b], approach=approach)
        assert out.collided[b] == ref[0]
        assert out.min_clearance[b] == pytest.approx(ref[1], abs=1e-9)
        assert (out.intimate_steps[b], out.personal_steps[b], out.steps[b]) == ref[2:5]
        assert out.reached_goal[b] == ref[5]
        np.testing.assert_allclose(out.final_position[b], ref[6], atol=1e-12)
    assert out.personal_steps.sum() > 0
    assert out.collided.any() and out.intimate_steps.sum() > 0
    assert sim.steps == 8 and sim.outcome is None  # the source simulator is untouched


def test_approach_time_is_the_mpc_like_slowdown_hand_computed():
    """Empty world, target 0.6 m ahead, T_a = 2.5 s, dt = 0.25 s: each step covers a tenth of the
    remaining distance (0.6 * 0.9^k left after k steps), far below the full-speed 1 m/s."""
    sc = builtin_scenario("free-aware")
    sim = CrowdSim(sc.replace(crowd=dataclasses.replace(sc.crowd, n_humans=(0, 0))), seed=1, episode=0)
    p = sim.robot_position.copy()
    heading = (sim.robot_goal - p) / np.linalg.norm(sim.robot_goal - p)
    target = p + 0.6 * heading
    out = rollout_batch(sim, target[None], target, switch_steps=8, n_steps=8, approach_time=2.5)
    np.testing.assert_allclose(out.final_position[0], target - 0.6 * 0.9**8 * heading, atol=1e-12)
    fast = rollout_batch(sim, target[None], target, switch_steps=8, n_steps=8)
    np.testing.assert_allclose(fast.final_position[0], target, atol=1e-12)  # 0.6 m: there in 3 steps


def test_batch_detects_a_head_on_collision_and_stops_there():
    sim = _busy_state("free-unaware", seed=3, episode=0, warmup=0)
    h = sim.human_positions[0]
    out = rollout_batch(sim, np.array([h, h + 0.1]), h, switch_steps=40, n_steps=40)
    assert out.collided.all() and (out.min_clearance < 0).all() and (out.steps < 40).all()
    # standing still (target and guide where the robot is): no collision here; the reference agrees
    p = sim.robot_position.copy()
    still = rollout_batch(sim, p[None], p, switch_steps=40, n_steps=40)
    ref = _reference(sim, p, p, 40, 40)
    assert not still.collided[0] and not ref[0] and still.steps[0] == ref[4] == 40


def test_batch_default_goals_are_the_simulators():
    sim = _busy_state("free-aware", seed=7, episode=1, warmup=3)
    t = sim.robot_position + np.array([[2.0, 1.0], [-1.0, 2.0]])
    a = rollout_batch(sim, t, sim.robot_goal, switch_steps=4, n_steps=10)
    b = rollout_batch(
        sim, t, sim.robot_goal, switch_steps=4, n_steps=10,
        goals=np.repeat(sim.human_goals[None], 2, 0), v_pref=np.repeat(sim.human_v_pref[None], 2, 0),
    )  # fmt: skip
    np.testing.assert_array_equal(a.final_position, b.final_position)
    np.testing.assert_array_equal(a.min_clearance, b.min_clearance)


def test_batch_replays_a_recording_like_the_simulator(replay_sim):
    sim = replay_sim
    rng = np.random.default_rng(2)
    dist = np.linalg.norm(sim.human_positions - sim.robot_position, axis=1)
    walkers = sim.human_positions[np.argsort(np.where(np.isnan(dist), np.inf, dist))[:2]]
    targets = np.concatenate([sim.robot_position + rng.uniform(-4, 4, size=(16, 2)), walkers, walkers + 0.3])
    guide = sim.robot_goal
    out = rollout_batch(sim, targets, guide, switch_steps=10, n_steps=20)
    for b in range(len(targets)):
        ref = _reference(sim, targets[b], guide, 10, 20)
        assert out.collided[b] == ref[0]
        assert out.min_clearance[b] == pytest.approx(ref[1], abs=1e-9)
        assert (out.intimate_steps[b], out.personal_steps[b], out.steps[b]) == ref[2:5]
        np.testing.assert_allclose(out.final_position[b], ref[6], atol=1e-12)
    assert out.collided.any() and not out.collided.all()
    assert sim.steps == 2  # untouched


def test_a_given_future_is_the_recordings_own_and_overrides_any_crowd(replay_sim):
    """``future=`` the recording's true future gives the replay's rollouts bit for bit; on a
    social-force crowd it replaces the crowd: a walker held still 2 m ahead on the robot's line is met
    at the step computed by hand, and nothing else is there."""
    sim = replay_sim
    targets = sim.robot_position + np.array([[3.0, 0.0], [0.0, 3.0], [-2.0, 2.0]])
    future = sim.true_future(12)[0].transpose(1, 0, 2)
    a = rollout_batch(sim, targets, sim.robot_goal, switch_steps=8, n_steps=12)
    b = rollout_batch(sim, targets, sim.robot_goal, switch_steps=8, n_steps=12, future=future)
    for field in dataclasses.fields(a):
        np.testing.assert_array_equal(getattr(a, field.name), getattr(b, field.name))
    free = _busy_state("free-unaware", seed=3, episode=0, warmup=0)
    p = free.robot_position
    hold = np.full((13, free.n_humans, 2), np.nan)
    hold[:, 0] = p + np.array([2.0, 0.0])  # centre 2 m ahead: surfaces 2 - 0.6 = 1.4 m apart
    out = rollout_batch(free, (p + np.array([[4.0, 0.0], [0.0, 4.0]])), p + np.array([0.0, 4.0]),
                        switch_steps=12, n_steps=12, future=hold)  # fmt: skip
    # 0.25 m per step at 1 m/s: the swept gap closes within step 6 (1.4 / 0.25 = 5.6)
    assert out.collided[0] and out.steps[0] == 6 and not out.collided[1]
    with pytest.raises(ValueError, match="future must have shape"):
        rollout_batch(free, p[None], p, switch_steps=2, n_steps=4, future=hold)


def test_batch_refuses_crowds_it_cannot_roll_out(replay_sim):
    sim = replay_sim
    with pytest.raises(ValueError, match="goals and v_pref must be None"):
        rollout_batch(sim, sim.robot_position[None], sim.robot_goal, switch_steps=2, n_steps=4, goals=sim.human_goals)
    sc = sim.scenario.replace(crowd=dataclasses.replace(sim.scenario.crowd, reactive=True, aware=True))
    reactive = CrowdSim(sc, seed=1, episode=0)
    with pytest.raises(ValueError, match="reactive"):
        rollout_batch(reactive, reactive.robot_position[None], reactive.robot_goal, switch_steps=2, n_steps=4)


@pytest.mark.parametrize(
    ("extent", "speed", "v_max"),
    [(2.0, 0.7, 1.0), (6.0, 2.5, 1.0), (4.0, 0.7, 3.0)],
    ids=["near", "far-fast-walkers", "fast-robot"],
)
def test_safety_filter_is_the_barrier_qp_of_its_docstring(slsqp_projection, extent, speed, v_max):
    """The kernel's DCBF filter against the QP over *every* condition, written from the docstring and
    solved by SLSQP: also with people far away walking fast towards the robot, and a fast robot
    (conditions the filter leaves out must be the ones no command within the speed limit breaks)."""
    from lrmpc.sim.batch import _safety_filter

    rng = np.random.default_rng(3)
    dt, gamma, margin, radius, checked, active_far = 0.25, 0.3, 0.15, 0.3, 0, 0
    for _ in range(300):
        n = int(rng.integers(1, 5))
        p0 = np.zeros(2)
        q = rng.uniform(-extent, extent, size=(n, 2))
        q = q[np.linalg.norm(q, axis=1) > 1.0]
        if not len(q):
            continue
        w = rng.normal(scale=speed, size=(len(q), 2))
        radii = np.full(len(q), 0.3)
        u_ref = v_max * rng.normal(size=2)
        u_ref *= min(1.0, v_max / np.linalg.norm(u_ref))
        p1 = p0 + dt * u_ref
        _safety_filter(p0, p1, q, w, radii, radius, np.zeros((0, 2)), np.zeros(0), gamma, margin, v_max, dt,
                       np.empty((len(q), 2)), np.empty(len(q)))  # fmt: skip
        d = np.linalg.norm(p0 - q, axis=1)
        h = d - radius - radii - margin
        nrm = (p0 - q) / d[:, None]
        A = -nrm * dt
        b = gamma * h - np.sum(nrm * w, axis=1) * dt
        ref = slsqp_projection(u_ref, A, b)
        if np.all(A @ ref <= b + 1e-7) and np.linalg.norm(ref) <= v_max:  # feasible, inside the speed disk
            np.testing.assert_allclose((p1 - p0) / dt, ref, atol=1e-5)
            checked += 1
            active_far += bool(np.any((A @ ref > b - 1e-6) & (h >= 2.5)))
    assert checked > 100
    if extent > 3.0:  # conditions of people more than 2.5 m away were binding, and met
        assert active_far > 0


@pytest.mark.parametrize("crowd", ["replay", "free-unaware"])
def test_safety_filtered_rollouts_dodge_the_people_they_would_walk_into(crowd, replay_sim):
    sim = replay_sim if crowd == "replay" else _busy_state(crowd, seed=5, episode=0, warmup=8)
    dist = np.linalg.norm(sim.human_positions - sim.robot_position, axis=1)
    near = sim.human_positions[np.argsort(np.where(np.isnan(dist), np.inf, dist))[:3]]
    rng = np.random.default_rng(0)
    targets = np.repeat(near, 8, axis=0) + rng.normal(0, 0.2, size=(24, 2))
    plain = rollout_batch(sim, targets, sim.robot_goal, switch_steps=12, n_steps=16)
    safe = rollout_batch(sim, targets, sim.robot_goal, switch_steps=12, n_steps=16, safety=(0.3, 0.15))
    assert plain.collided.sum() >= 8
    assert not safe.collided.any()
    assert (safe.min_clearance > 0).all()


def test_obstacle_safety_keeps_every_rollout_off_the_obstacles_and_leaves_the_humans_alone():
    from lrmpc.sim.scenario import CrowdConfig, ObstacleConfig

    # no one about, a 1 m obstacle across the straight line from the start (-8, -8) to the target (-4, -3.5)
    sc = builtin_scenario("free-unaware").replace(
        obstacles=(ObstacleConfig((-6.0, -6.0), 1.0),), crowd=CrowdConfig(n_humans=(0, 0), aware=False)
    )
    sim = CrowdSim(sc, seed=1, episode=0)
    target = np.array([[-4.0, -3.5]])
    plain = rollout_batch(sim, target, target[0], switch_steps=40, n_steps=40, safety=(0.3, 0.15), filtered=False)
    kept = rollout_batch(
        sim, target, target[0], switch_steps=40, n_steps=40, safety=(0.3, 0.15), filtered=False, obstacle_safety=True
    )
    assert plain.collided[0] and not kept.collided[0]
    assert kept.min_clearance[0] > 0
    assert np.linalg.norm(kept.final_position[0] - target[0]) < 1.0  # it slid round the obstacle, nearly there
    # among people and no obstacle the option changes nothing: the humans are the controller's business
    busy = _busy_state("free-unaware", seed=5, episode=0, warmup=8)
    near = busy.human_positions[np.argsort(np.linalg.norm(busy.human_positions - busy.robot_position, axis=1))[:3]]
    a = rollout_batch(busy, near, busy.robot_goal, switch_steps=12, n_steps=16, safety=(0.3, 0.15), filtered=False)
    b = rollout_batch(
        busy, near, busy.robot_goal, switch_steps=12, n_steps=16, safety=(0.3, 0.15), filtered=False,
        obstacle_safety=True,
    )  # fmt: skip
    assert a.collided.any()
    np.testing.assert_array_equal(a.final_position, b.final_position)
    np.testing.assert_array_equal(a.collided, b.collided)
