import numpy as np
import pytest

from lrmpc.sim.geometry import circle_polygon, clip_speed, swept_min_distance
from lrmpc.sim.humans._sf_kernel import swept_min_distances


def test_swept_min_distance_hand_cases():
    # Passing straight through the origin: closest approach 0 at mid-step.
    assert swept_min_distance(np.array([-2.0, 0.0]), np.array([2.0, 0.0])) == pytest.approx(0.0)
    # Passing at offset 0.5: closest approach 0.5.
    assert swept_min_distance(np.array([-2.0, 0.5]), np.array([2.0, 0.5])) == pytest.approx(0.5)
    # Moving away: the start is the closest point.
    assert swept_min_distance(np.array([1.0, 0.0]), np.array([3.0, 0.0])) == pytest.approx(1.0)
    # Not moving.
    assert swept_min_distance(np.array([3.0, 4.0]), np.array([3.0, 4.0])) == pytest.approx(5.0)


def test_compiled_swept_distance_matches_reference():
    rng = np.random.default_rng(3)
    p0, p1 = rng.normal(size=2), rng.normal(size=2)
    q0, q1 = rng.normal(size=(50, 2)), rng.normal(size=(50, 2))
    np.testing.assert_allclose(swept_min_distances(p0, p1, q0, q1), swept_min_distance(p0 - q0, p1 - q1), atol=1e-12)


def test_clip_speed():
    v = clip_speed(np.array([[3.0, 4.0], [0.3, 0.4]]), 1.0)
    np.testing.assert_allclose(v, [[0.6, 0.8], [0.3, 0.4]])


def test_circle_polygon_contains_circle_and_is_ccw():
    poly = circle_polygon((1.0, 2.0), 1.0, 16)
    edges = np.roll(poly, -1, axis=0) - poly
    to_center = np.array([1.0, 2.0]) - poly
    cross = edges[:, 0] * to_center[:, 1] - edges[:, 1] * to_center[:, 0]
    assert np.all(cross > 0)  # centre on the left of every edge: counter-clockwise
    mid = 0.5 * (poly + np.roll(poly, -1, axis=0))
    assert np.all(np.linalg.norm(mid - [1.0, 2.0], axis=1) >= 1.0 - 1e-12)


def test_step_contacts_matches_the_numpy_reference():
    from lrmpc.sim.humans._sf_kernel import step_contacts

    rng = np.random.default_rng(11)
    for _ in range(200):
        n, k = int(rng.integers(0, 8)), int(rng.integers(0, 3))
        p0 = rng.uniform(-2, 2, 2)
        p1 = p0 + rng.uniform(-0.5, 0.5, 2)
        q0 = rng.uniform(-2, 2, (n, 2))
        q1 = q0 + rng.uniform(-0.5, 0.5, (n, 2))
        radii, obs_c, obs_r = rng.uniform(0.1, 0.5, n), rng.uniform(-2, 2, (k, 2)), rng.uniform(0.2, 1.0, k)
        goal, goals = rng.uniform(-2, 2, 2), q1 + rng.uniform(-0.6, 0.6, (n, 2))
        min_h, hit_h, hit_o, reached, redraw = step_contacts(
            p0, p1, q0, q1, radii, 0.3, obs_c, obs_r, goal, 0.4, goals, 0.3**2
        )
        d_h = swept_min_distance(p0 - q0, p1 - q1)
        assert min_h == (pytest.approx(d_h.min(), abs=1e-12) if n else np.inf)
        assert hit_h == bool((d_h < 0.3 + radii).any())
        assert hit_o == bool((swept_min_distance(p0 - obs_c, p1 - obs_c) < 0.3 + obs_r).any())
        assert reached == bool(swept_min_distance(p0 - goal, p1 - goal) <= 0.4)
        np.testing.assert_array_equal(redraw, np.flatnonzero(np.linalg.norm(goals - q1, axis=1) < 0.3))


def test_within_range_matches_numpy():
    from lrmpc.sim.humans._sf_kernel import within_range

    rng = np.random.default_rng(2)
    pts, c = rng.uniform(-6, 6, (500, 2)), np.array([0.5, -0.25])
    pts[0] = c + [5.0, 0.0]  # exactly on the boundary counts as inside
    np.testing.assert_array_equal(within_range(pts, c, 5.0), np.linalg.norm(pts - c, axis=1) <= 5.0)
    assert within_range(pts, c, 5.0)[0]
    assert within_range(np.zeros((0, 2)), c, 5.0).shape == (0,)


def test_closest_in_halfplanes_hand_computed():
    from lrmpc.sim.geometry import closest_in_halfplanes

    A = np.array([[1.0, 0.0], [0.0, 1.0]])  # x <= 0.5, y <= 0.2: the corner is the answer
    vx, vy, viol = closest_in_halfplanes(A, np.array([0.5, 0.2]), 2, 1.0, 1.0)
    assert (vx, vy) == pytest.approx((0.5, 0.2)) and viol <= 1e-9
    vx, vy, viol = closest_in_halfplanes(A, np.array([0.5, 0.2]), 1, 1.0, 1.0)  # only the first row
    assert (vx, vy) == pytest.approx((0.5, 1.0))
    assert closest_in_halfplanes(A, np.array([2.0, 2.0]), 2, 1.0, 1.0) == (1.0, 1.0, -1.0)  # u is feasible
    # x <= -1 and -x <= -1 (x >= 1) cannot both hold: the least violating candidate is v = 0 (1 m/s off each)
    vx, vy, viol = closest_in_halfplanes(np.array([[1.0, 0.0], [-1.0, 0.0]]), np.array([-1.0, -1.0]), 2, 0.3, 0.4)
    assert (vx, vy, viol) == pytest.approx((0.0, 0.0, 1.0))
