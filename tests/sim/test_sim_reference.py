"""CrowdSim's compiled step against a plain numpy episode written from the documented rules.

The reference below uses only numpy, the readable social-force equations
(:func:`social_force_accelerations`) and the swept distance of :mod:`lrmpc.sim.geometry`: uniform
rejection sampling for starts and goals (candidates ``low + span * U[0, 1)`` accepted in the order
drawn, from the episode's layout and goal-redraw streams), an explicit social-force step with the
speed clipped to ``v_max``, swept robot-human and robot-obstacle contacts, and a new goal for every
human that comes within the goal tolerance. Whole episodes must agree to rounding.
"""

import numpy as np
import pytest

from lrmpc.sim import CrowdSim, builtin_scenario
from lrmpc.sim.geometry import swept_min_distance
from lrmpc.sim.humans import social_force_accelerations
from lrmpc.sim.scenario import CrowdConfig
from lrmpc.sim.simulator import episode_rngs


def reference_points(rng, n, sc, avoid, avoid_dist, min_sep):
    c = sc.crowd
    hx, hy = sc.arena_size[0] / 2 - c.radius, sc.arena_size[1] / 2 - c.radius
    out = []
    while len(out) < n:
        for u in rng.random((max(16, 4 * (n - len(out))), 2)):
            if len(out) == n:
                break
            p = np.array([-hx, -hy]) + np.array([2 * hx, 2 * hy]) * u
            if any(np.hypot(*(p - o.center)) < o.radius + c.radius + 0.1 for o in sc.obstacles):
                continue
            if any(np.hypot(*(p - a)) < avoid_dist for a in avoid):
                continue
            if min_sep > 0 and any(np.sum((q - p) ** 2) < min_sep**2 for q in out):
                continue
            out.append(p)
    return np.array(out).reshape(n, 2)


def reference_episode(sc, seed, episode, actions):
    """Yield ``(robot, humans, velocities, goals, outcome, min_h)`` after every step."""
    layout, goal_rng, _ = episode_rngs(seed, episode)
    c, r, sf = sc.crowd, sc.robot, sc.crowd.social_force
    n = int(layout.integers(c.n_humans[0], c.n_humans[1] + 1))
    p, goal = np.array(r.start, float), np.array(r.goal, float)
    q = reference_points(layout, n, sc, [p, goal], c.clearance, 2 * c.radius + 0.1)
    goals = reference_points(layout, n, sc, [p, goal], c.clearance, 2 * c.radius + 0.1)
    w, radii, vpref = np.zeros((n, 2)), np.full(n, c.radius), np.full(n, c.v_pref)
    obs_c = np.array([o.center for o in sc.obstacles], float).reshape(-1, 2)
    obs_r = np.array([o.radius for o in sc.obstacles], float)
    for k, a in enumerate(actions):
        u = a * min(1.0, r.v_max / np.linalg.norm(a))
        acc = social_force_accelerations(
            q,
            w,
            radii,
            goals,
            vpref,
            sf,
            others_pos=p[None] if c.aware else None,
            others_radii=np.array([r.radius]) if c.aware else None,
            obstacle_centers=obs_c,
            obstacle_radii=obs_r,
            half_extent=(sc.arena_size[0] / 2, sc.arena_size[1] / 2),
        )
        w1 = w + sc.dt * acc
        speed = np.linalg.norm(w1, axis=1, keepdims=True)
        w1 = np.where(speed > c.v_max, w1 * c.v_max / np.maximum(speed, 1e-12), w1)
        q1, p1 = q + sc.dt * w1, p + sc.dt * u
        d_h = swept_min_distance(p - q, p1 - q1)
        hit = (d_h < r.radius + radii).any() or (swept_min_distance(p - obs_c, p1 - obs_c) < r.radius + obs_r).any()
        reached = swept_min_distance(p - goal, p1 - goal) <= r.goal_tolerance
        redraw = np.flatnonzero(np.linalg.norm(goals - q1, axis=1) < c.goal_tolerance)
        if len(redraw):
            goals[redraw] = reference_points(goal_rng, len(redraw), sc, [], 0.0, 0.0)
        p, q, w = p1, q1, w1
        outcome = "collision" if hit else "success" if reached else "timeout" if k + 1 >= sc.max_steps else None
        yield p, q, w, goals, outcome, d_h.min() if n else np.inf


@pytest.mark.parametrize(
    ("name", "aware", "n"), [("free-unaware", False, 5), ("obstacle-unaware", False, 30), ("obstacle-aware", True, 12)]
)
def test_episode_matches_the_numpy_reference(name, aware, n):
    base = builtin_scenario(name)
    sc = base.replace(crowd=CrowdConfig(**{**base.crowd.__dict__, "n_humans": (n, n), "aware": aware}))
    actions = np.random.default_rng(3).uniform(-0.6, 0.6, (120, 2))
    actions[::10] *= 4  # and now and then one beyond v_max (clipped)
    sim = CrowdSim(sc, seed=4, episode=2)
    redraws = 0
    for k, (p, q, w, goals, outcome, min_h) in enumerate(reference_episode(sc, 4, 2, actions)):
        before = sim.human_goals.copy()
        res = sim.step(actions[k])
        redraws += int((sim.human_goals != before).any())
        np.testing.assert_allclose(sim.robot_position, p, rtol=0, atol=1e-9)
        np.testing.assert_allclose(sim.human_positions, q, rtol=0, atol=1e-9)
        np.testing.assert_allclose(sim.human_velocities, w, rtol=0, atol=1e-9)
        np.testing.assert_allclose(sim.human_goals, goals, rtol=0, atol=1e-9)
        assert res.min_human_distance == pytest.approx(min_h, abs=1e-9)
        assert res.outcome == outcome
        if outcome is not None:
            break
    assert k >= 20  # a real stretch of the episode was compared
    assert n < 30 or redraws > 0  # and the dense crowd drew new goals on the way


def test_step_returns_fresh_arrays():
    sim = CrowdSim(builtin_scenario("free-unaware"), seed=0, episode=0)
    q, w, p = sim.human_positions, sim.human_velocities, sim.robot_position
    q_copy = q.copy()
    sim.step(np.array([0.5, 0.0]))
    assert sim.human_positions is not q and sim.human_velocities is not w and sim.robot_position is not p
    np.testing.assert_array_equal(q, q_copy)  # the previous state is left as it was
