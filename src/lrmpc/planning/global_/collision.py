"""Vectorised validity checks of points and segments against a :class:`~lrmpc.planning.global_.base.World`.

A point is *free* when it lies inside the world's bounds and outside every circle inflated by the
world's ``clearance`` (robot radius plus margin) plus a tiny numerical ``margin``. A segment is free
when both end points are free and its closest approach to every obstacle centre is at least the
inflated radius: the check is exact for circles (no sampling resolution), and the bounds, a convex
rectangle, contain the whole segment once they contain its end points.
"""

from __future__ import annotations

import numpy as np

from lrmpc.planning.global_ import _rrt_kernels as _k
from lrmpc.planning.global_.base import World


class CollisionChecker:
    """Free-space tests for ``world``; ``margin`` m is added to every inflated radius (default 1 mm)
    so that paths which graze an inflated obstacle stay valid under round-off."""

    def __init__(self, world: World, margin: float = 1e-3):
        self.world = world
        xmin, ymin, xmax, ymax = (float(v) for v in world.bounds)
        if not xmin < xmax or not ymin < ymax:
            raise ValueError(f"world bounds must be (xmin, ymin, xmax, ymax) with min < max, got {world.bounds}")
        self.lo = np.array([xmin, ymin])
        self.hi = np.array([xmax, ymax])
        self.centers = np.asarray(world.obstacles.centers, float).reshape(-1, 2)
        self.radii = np.asarray(world.obstacles.radii, float) + float(world.clearance) + float(margin)
        self._r2 = self.radii**2
        self.centers = np.array(self.centers, float, order="C")  # own, writable: one compiled type for the kernels

    def in_bounds(self, points) -> np.ndarray:
        """``(M,)`` bool: rows of ``points`` ``(M, 2)`` inside the bounds (edges included)."""
        p = np.asarray(points, float).reshape(-1, 2)
        return (p[:, 0] >= self.lo[0]) & (p[:, 0] <= self.hi[0]) & (p[:, 1] >= self.lo[1]) & (p[:, 1] <= self.hi[1])

    def points_free(self, points) -> np.ndarray:
        """``(M,)`` bool: rows of ``points`` ``(M, 2)`` that are in bounds and outside every inflated circle."""
        p = np.asarray(points, float).reshape(-1, 2)
        ok = self.in_bounds(p)
        if len(self.radii):
            d = p[:, None, :] - self.centers[None, :, :]
            ok &= np.all(np.einsum("mkj,mkj->mk", d, d) >= self._r2, axis=1)
        return ok

    def point_free(self, point) -> bool:
        """Whether one point ``(2,)`` is free (a fast path of :meth:`points_free`)."""
        return _k.point_free(float(point[0]), float(point[1]), self.lo, self.hi, self.centers, self._r2)

    def segments_free(self, a, b) -> np.ndarray:
        """``(M,)`` bool: segments ``a[i] -> b[i]`` (``(M, 2)`` each, or one side ``(2,)`` broadcast) free.

        The closest point of a segment to a centre ``c`` is ``a + t d``, ``d = b - a``,
        ``t = clip((c - a) . d / max(|d|^2, 1e-18), 0, 1)``; free when ``|c - a - t d|^2 >= r^2``."""
        a = np.ascontiguousarray(a, dtype=float).reshape(-1, 2)
        b = np.ascontiguousarray(b, dtype=float).reshape(-1, 2)
        if len(a) != len(b) and 1 not in (len(a), len(b)):
            raise ValueError(f"segments_free needs as many start as end points (or one), got {len(a)} and {len(b)}")
        out = np.empty(0 if min(len(a), len(b)) == 0 else max(len(a), len(b)), bool)
        if len(out):
            _k.segments_free_into(a, b, self.lo, self.hi, self.centers, self._r2, out)
        return out

    def segment_free(self, a, b) -> bool:
        """Whether one segment ``a -> b`` (``(2,)`` each) is free (a fast path of :meth:`segments_free`;
        a segment shorter than 1e-9 m is checked as its start point)."""
        return _k.segment_free(
            float(a[0]), float(a[1]), float(b[0]), float(b[1]), self.lo, self.hi, self.centers, self._r2
        )

    def point_in_bounds(self, point) -> bool:
        x, y = float(point[0]), float(point[1])
        return bool(self.lo[0] <= x <= self.hi[0] and self.lo[1] <= y <= self.hi[1])

    def path_free(self, waypoints) -> bool:
        """Whether every segment of the polyline ``(P, 2)`` is free (a single point: whether it is free)."""
        wp = np.asarray(waypoints, float).reshape(-1, 2)
        if len(wp) == 1:
            return self.point_free(wp[0])
        return bool(np.all(self.segments_free(wp[:-1], wp[1:])))

    def explain(self, point, label: str) -> str | None:
        """Why ``point`` is not free, as a sentence starting with ``label`` (None when it is free)."""
        p = np.asarray(point, float).reshape(2)
        if not np.all(np.isfinite(p)):
            return f"{label} {tuple(p.tolist())} is not finite"
        if not self.in_bounds(p)[0]:
            return f"{label} ({p[0]:.3f}, {p[1]:.3f}) lies outside the world bounds {tuple(self.world.bounds)}"
        if len(self.radii):
            dist = np.linalg.norm(self.centers - p, axis=1)
            inside = np.flatnonzero(dist < self.radii)
            if len(inside):
                k = int(inside[np.argmin(dist[inside])])
                c = self.centers[k]
                return (
                    f"{label} ({p[0]:.3f}, {p[1]:.3f}) lies inside obstacle {k} (centre ({c[0]:.3f}, {c[1]:.3f}), "
                    f"radius {self.world.obstacles.radii[k]:.3f} m inflated by clearance {self.world.clearance:.3f} m; "
                    f"distance to centre {dist[k]:.3f} m)"
                )
        return None
