"""The compiled loops of Multi-RRT against the plain numpy expressions they stand for."""

import math

import numpy as np
import pytest

from lrmpc.planning.global_ import _rrt_kernels as K
from lrmpc.planning.global_.base import World
from lrmpc.planning.global_.collision import CollisionChecker
from lrmpc.sim.types import StaticObstacles


def numpy_segments_free(a, b, lo, hi, centers, r2):
    """Bounds of both ends, then the closest point ``a + t d`` of each segment to each centre."""

    def inb(p):
        return (p[:, 0] >= lo[0]) & (p[:, 0] <= hi[0]) & (p[:, 1] >= lo[1]) & (p[:, 1] <= hi[1])

    a, b = np.broadcast_arrays(a, b)
    d = b - a
    ac = centers[None] - a[:, None]
    dd = np.maximum((d * d).sum(-1), 1e-18)
    t = np.clip((ac * d[:, None]).sum(-1) / dd[:, None], 0.0, 1.0)
    e = ac - t[..., None] * d[:, None]
    return inb(a) & inb(b) & ((e * e).sum(-1) >= r2).all(axis=1)


@pytest.fixture
def scene():
    rng = np.random.default_rng(5)
    centers = rng.uniform(-4, 4, (12, 2))
    radii = rng.uniform(0.2, 0.9, 12)
    world = World((-5.0, -5.0, 5.0, 5.0), StaticObstacles(centers, radii), 0.4)
    return rng, CollisionChecker(world)


def test_segment_and_point_checks_match_numpy(scene):
    rng, ch = scene
    a, b = rng.uniform(-5.5, 5.5, (400, 2)), rng.uniform(-5.5, 5.5, (400, 2))
    ref = numpy_segments_free(a, b, ch.lo, ch.hi, ch.centers, ch._r2)
    assert 20 < ref.sum() < 380  # both outcomes occur
    np.testing.assert_array_equal(ch.segments_free(a, b), ref)
    np.testing.assert_array_equal(
        ch.segments_free(a[0], b), numpy_segments_free(a[:1], b, ch.lo, ch.hi, ch.centers, ch._r2)
    )
    assert [ch.segment_free(p, q) for p, q in zip(a, b)] == ref.tolist()
    pts_ref = ch.in_bounds(a) & ((((a[:, None] - ch.centers[None]) ** 2).sum(-1)) >= ch._r2).all(axis=1)
    assert [ch.point_free(p) for p in a] == pts_ref.tolist()
    assert ch.segments_free(np.zeros((0, 2)), np.zeros((0, 2))).shape == (0,)
    with pytest.raises(ValueError, match="as many start as end points"):
        ch.segments_free(a[:3], b[:2])


def test_nearest_node_matches_argmin():
    rng = np.random.default_rng(1)
    xy, label = rng.uniform(-5, 5, (50, 2)), rng.integers(0, 3, 50)
    for _ in range(50):
        q = rng.uniform(-5, 5, 2)
        d2 = ((xy[:40] - q) ** 2).sum(1)
        i, d = K.nearest_node(xy, label, 40, q[0], q[1], -1)
        assert (i, d) == (int(np.argmin(d2)), d2.min())
        members = np.flatnonzero(label[:40] == 2)
        assert K.nearest_node(xy, label, 40, q[0], q[1], 2)[0] == members[np.argmin(d2[members])]


def test_extend_chain_matches_the_stepped_segment(scene):
    rng, ch = scene
    pts = np.empty((6, 2))
    seen = set()
    for _ in range(300):
        base, q = rng.uniform(-5, 5, 2), rng.uniform(-5, 5, 2)
        n_ok = K.extend_chain(base[0], base[1], q[0], q[1], 1.0, 6, ch.lo, ch.hi, ch.centers, ch._r2, pts)
        delta = q - base
        dist = float(np.hypot(*delta))
        n = min(6, math.ceil(dist / 1.0))
        ref_pts = base + (np.minimum(np.arange(1, n + 1) * 1.0, dist) / dist)[:, None] * delta
        ok = numpy_segments_free(np.vstack([base[None], ref_pts[:-1]]), ref_pts, ch.lo, ch.hi, ch.centers, ch._r2)
        expect = n if ok.all() else int(np.argmin(ok))
        assert n_ok == expect
        np.testing.assert_array_equal(pts[:n_ok], ref_pts[:n_ok])
        seen.add(min(n_ok, 1) + (n_ok == n))
    assert seen == {0, 1, 2}  # blocked at once, blocked on the way, and reached
    assert K.extend_chain(1.0, 1.0, 1.0, 1.0, 1.0, 6, ch.lo, ch.hi, ch.centers, ch._r2, pts) == -1


def test_connect_pairs_matches_sorted_numpy_pairs():
    rng = np.random.default_rng(2)
    xy, label = rng.uniform(-4, 4, (80, 2)), rng.integers(0, 4, 80)
    xy[70:] = np.round(xy[70:], 0)  # some exact ties in distance
    n, first = 78, 72
    label[first:n] = 1
    diff = xy[first:n, None] - xy[None, :n]
    d2 = (diff * diff).sum(-1)
    d2[:, label[:n] == 1] = np.inf
    flat = np.flatnonzero(d2 <= 6.25)
    flat = flat[np.argsort(d2.ravel()[flat], kind="stable")]
    out = np.empty((n - first) * n, np.int64)
    k = K.connect_pairs(xy, label, first, n, 6.25, 1000, out)
    assert k > 10
    np.testing.assert_array_equal(out[:k], flat)
    k = K.connect_pairs(xy, label, first, n, 6.25, 3, out)  # the 3 closest pairs per other tree
    capped = [f for f in flat if sum(label[g % n] == label[f % n] for g in flat[: list(flat).index(f)]) < 3]
    assert k == len(capped) < len(flat)
    np.testing.assert_array_equal(out[:k], capped)
