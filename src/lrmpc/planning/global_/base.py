"""The GlobalPlanner protocol (OMPL-like: a world, a problem, a time budget) and path helpers."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from lrmpc.sim.types import StaticObstacles


@dataclass(frozen=True)
class World:
    """What a global planner plans in: arena ``bounds`` (xmin, ymin, xmax, ymax) m, static
    ``obstacles``, and the ``clearance`` m (robot radius plus margin) by which they are inflated."""

    bounds: tuple[float, float, float, float]
    obstacles: StaticObstacles
    clearance: float = 0.4

    @classmethod
    def from_scenario(cls, scenario, margin: float = 0.1) -> World:
        obstacles = StaticObstacles(
            np.array([o.center for o in scenario.obstacles], float).reshape(-1, 2),
            np.array([o.radius for o in scenario.obstacles], float),
        )
        return cls(scenario.bounds, obstacles, scenario.robot.radius + margin)


@dataclass(frozen=True)
class GlobalPath:
    """A planned path: ``waypoints`` ``(P, 2)`` from start to goal, its ``length_m``, the planning
    time ``plan_ms`` and ``found`` (False: no path within the budget; ``waypoints`` is then the
    best partial guidance, at least the start)."""

    waypoints: np.ndarray
    length_m: float
    plan_ms: float
    found: bool


@runtime_checkable
class GlobalPlanner(Protocol):
    """Plans a path from ``start`` to ``goal`` in ``world`` within ``budget_s`` seconds."""

    def plan(self, start, goal, world: World, budget_s: float) -> GlobalPath: ...


def path_length(waypoints: np.ndarray) -> float:
    """Length (m) of a polyline ``(P, 2)``."""
    return float(np.linalg.norm(np.diff(waypoints, axis=0), axis=1).sum()) if len(waypoints) > 1 else 0.0


def lookahead_point(waypoints: np.ndarray, position, distance: float) -> np.ndarray:
    """The point of the polyline ``(P, 2)`` at arc length ``distance`` m beyond the point of the
    path closest to ``position`` (clamped to the path's end). Returns ``(2,)``."""
    wp = np.asarray(waypoints, float)
    p = np.asarray(position, float)
    if len(wp) == 1:
        return wp[0].copy()
    a, b = wp[:-1], wp[1:]
    seg = b - a
    seg_len = np.linalg.norm(seg, axis=1)
    t = np.clip(np.einsum("ij,ij->i", p - a, seg) / np.maximum(seg_len**2, 1e-12), 0.0, 1.0)
    closest = a + t[:, None] * seg
    i = int(np.argmin(np.linalg.norm(closest - p, axis=1)))
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    target = cum[i] + t[i] * seg_len[i] + distance
    if target >= cum[-1]:
        return wp[-1].copy()
    j = int(np.searchsorted(cum, target, side="right") - 1)
    frac = (target - cum[j]) / max(seg_len[j], 1e-12)
    return a[j] + frac * seg[j]


class StraightLinePlanner:
    """The trivial global planner: the straight segment from start to goal (obstacles ignored)."""

    def plan(self, start, goal, world: World, budget_s: float) -> GlobalPath:
        wp = np.array([start, goal], float)
        return GlobalPath(wp, path_length(wp), 0.0, True)
