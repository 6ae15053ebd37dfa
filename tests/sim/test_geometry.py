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
