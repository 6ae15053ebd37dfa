"""Reference values for global paths: the exact shortest path around a single circle.

For a single disc of radius ``R`` (already inflated by the clearance) and end points outside it,
the shortest path either is the straight segment (when it does not enter the disc) or consists
of the tangent from the start to the circle, the shorter arc between the two tangent points and
the tangent from the circle to the goal. With ``d_s, d_g`` the distances of the end points from
the centre and ``theta`` the angle between them seen from the centre, the length is

``sqrt(d_s^2 - R^2) + sqrt(d_g^2 - R^2) + R * (theta - acos(R / d_s) - acos(R / d_g))``.
"""

from __future__ import annotations

import math

import numpy as np


def shortest_length_around_circle(start, goal, center, radius: float) -> float:
    """Length (m) of the shortest path from ``start`` to ``goal`` avoiding the open disc (``center``, ``radius``)."""
    s = np.asarray(start, float) - np.asarray(center, float)
    g = np.asarray(goal, float) - np.asarray(center, float)
    ds, dg = float(np.linalg.norm(s)), float(np.linalg.norm(g))
    if ds < radius or dg < radius:
        raise ValueError("start and goal must lie outside the circle")
    d = g - s
    dd = float(d @ d)
    t = 0.0 if dd == 0.0 else min(1.0, max(0.0, -float(s @ d) / dd))
    if float(np.linalg.norm(s + t * d)) >= radius:
        return math.sqrt(dd)
    theta = math.acos(max(-1.0, min(1.0, float(s @ g) / (ds * dg))))
    arc = theta - math.acos(radius / ds) - math.acos(radius / dg)
    return math.sqrt(ds**2 - radius**2) + math.sqrt(dg**2 - radius**2) + radius * max(arc, 0.0)
