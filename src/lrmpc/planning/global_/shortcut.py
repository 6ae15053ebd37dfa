"""Shortcutting of collision-free polylines (Multi-RRT's path smoothing, paper Sec. III.C)."""

from __future__ import annotations

import numpy as np

from lrmpc.planning.global_.base import path_length
from lrmpc.planning.global_.collision import CollisionChecker


def shortcut_path(waypoints, checker: CollisionChecker, rounds: int = 4) -> np.ndarray:
    """Shorten a collision-free polyline ``(P, 2)`` while keeping it collision-free and its end points.

    Greedy farthest-visible pulling (from each kept vertex jump to the farthest later vertex whose
    straight segment is free; all later vertices are checked at once), then ``rounds`` times: cut
    every corner as deeply as is free (the corner ``v`` between ``p`` and ``n`` is replaced by
    ``v + t (p - v)`` and ``v + t (n - v)`` for the largest free ``t`` of a few fractions, all tested
    at once) and pull again. The vertices slide towards the taut (locally shortest) path, which
    wraps the inflated circles as a fine polygon. Never longer than the input.
    """
    wp = as_polyline(waypoints)
    out = _greedy_pull(wp, checker)
    for _ in range(rounds):
        if len(out) <= 2:
            break
        out = _greedy_pull(_cut_corners(out, checker), checker)
    return out if path_length(out) <= path_length(wp) else wp


_CUT_FRACTIONS = np.array([0.95, 0.8, 0.6, 0.4, 0.25, 0.12, 0.05, 0.02])


def _cut_corners(wp: np.ndarray, checker: CollisionChecker) -> np.ndarray:
    out = [wp[0]]
    for i in range(1, len(wp) - 1):
        p, v, n = out[-1], wp[i], wp[i + 1]
        t = _CUT_FRACTIONS[:, None]
        a, b = v + t * (p - v), v + t * (n - v)
        free = checker.segments_free(a, b)
        if free.any():
            k = int(np.argmax(free))
            out.extend([a[k], b[k]])
        else:
            out.append(v)
    out.append(wp[-1])
    return np.array(out)


def _greedy_pull(wp: np.ndarray, checker: CollisionChecker) -> np.ndarray:
    keep = [0]
    i, last = 0, len(wp) - 1
    while i < last:
        later = wp[i + 1 :]
        free = checker.segments_free(wp[i], later)
        free[0] = True  # an edge of a valid path (guards against round-off on the margin)
        i = i + 1 + int(np.flatnonzero(free)[-1])
        keep.append(i)
    return wp[keep]


def as_polyline(points) -> np.ndarray:
    """``points`` as a float ``(P, 2)`` polyline (at least one point, else ``ValueError``)."""
    wp = np.asarray(points, float).reshape(-1, 2)
    if len(wp) == 0:
        raise ValueError("a path needs at least one point")
    return wp
