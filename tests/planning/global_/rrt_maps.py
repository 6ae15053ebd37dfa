"""Maps and an independent path check for the global-planner tests (imported by the test modules beside it)."""

from __future__ import annotations

import numpy as np

from lrmpc.planning.global_.base import World
from lrmpc.sim.scenario import builtin_scenario
from lrmpc.sim.types import StaticObstacles

BOUNDS = (-10.0, -10.0, 10.0, 10.0)


def wall_world(gap_x: float = 3.0, free_width: float = 0.6, closed: bool = False, clearance: float = 0.4) -> World:
    """A wall of r = 0.5 m circles along y = 0 with one passage at ``gap_x`` whose free width for the
    robot's centre (between the inflated circles) is ``free_width`` m; ``closed``: no passage."""
    r = 0.5
    xs = list(np.arange(-10.0, 10.01, 0.8))
    centers = [(x, 0.0) for x in xs]
    if not closed:
        half = r + clearance + free_width / 2
        centers = [(x, 0.0) for x in xs if abs(x - gap_x) >= half]
        centers += [(gap_x - half, 0.0), (gap_x + half, 0.0)]
    c = np.array(centers)
    return World(BOUNDS, StaticObstacles(c, np.full(len(c), r)), clearance)


def cluttered_world(seed: int, n: int = 25, keep_free=((-8.0, -8.0), (8.0, 8.0)), clearance: float = 0.4) -> World:
    """``n`` random circles (r 0.3-1.0 m) kept off the points in ``keep_free``."""
    rng = np.random.default_rng(seed)
    centers, radii = [], []
    while len(centers) < n:
        c, r = rng.uniform(-8.5, 8.5, 2), rng.uniform(0.3, 1.0)
        if all(np.linalg.norm(c - np.array(p)) > r + clearance + 0.5 for p in keep_free):
            centers.append(c)
            radii.append(r)
    return World(BOUNDS, StaticObstacles(np.array(centers), np.array(radii)), clearance)


def assert_path_valid(waypoints, start, goal, world: World, resolution: float = 0.005) -> None:
    """Independent check: the polyline starts at ``start``, ends at ``goal`` and every point on it,
    sampled every ``resolution`` m, is in bounds and outside every inflated circle."""
    wp = np.asarray(waypoints, float)
    np.testing.assert_allclose(wp[0], start, atol=1e-9)
    np.testing.assert_allclose(wp[-1], goal, atol=1e-9)
    pts = [wp[:1]]
    for a, b in zip(wp[:-1], wp[1:]):
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / resolution)) + 1)
        pts.append(a + np.linspace(0.0, 1.0, n)[:, None] * (b - a))
    pts = np.vstack(pts)
    xmin, ymin, xmax, ymax = world.bounds
    assert np.all((pts[:, 0] >= xmin) & (pts[:, 0] <= xmax) & (pts[:, 1] >= ymin) & (pts[:, 1] <= ymax))
    if len(world.obstacles):
        d = np.linalg.norm(pts[:, None, :] - world.obstacles.centers[None], axis=2)
        clearance = d - (world.obstacles.radii + world.clearance)[None]
        assert clearance.min() >= -1e-9, f"path enters an inflated obstacle by {-clearance.min():.4f} m"


def paper_world() -> World:
    return World.from_scenario(builtin_scenario("obstacle-aware"))
