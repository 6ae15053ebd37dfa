"""What a planner sees: the robot's own state, the sensed humans and the static obstacles.

These are the simulator's only outputs to planners; no simulator internals leak through.
Units: metres, m/s, seconds, world frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def _frozen(a, shape_tail: tuple[int, ...], name: str) -> np.ndarray:
    arr = np.array(a, dtype=float)
    if arr.ndim != 1 + len(shape_tail) or arr.shape[1:] != shape_tail:
        raise ValueError(f"{name} must have shape (N, {', '.join(map(str, shape_tail))}), got {arr.shape}")
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True)
class RobotState:
    """The robot: ``position`` (2,), ``velocity`` (2,), ``radius`` m, ``v_max`` m/s, ``goal`` (2,)."""

    position: np.ndarray
    velocity: np.ndarray
    radius: float
    v_max: float
    goal: np.ndarray


@dataclass(frozen=True)
class HumanArrays:
    """The humans the robot senses at one instant.

    Only *sensed* humans are included: a human is sensed when the distance between the
    robot's centre and the human's centre is ``<= sensing_range`` (5 m by default). Humans
    further away are removed before any planner sees them (the mask is applied by filtering,
    so a planner cannot read what the robot cannot sense).

    ``positions`` and ``velocities`` are ``(M, 2)``, ``radii`` is ``(M,)``; ``ids`` ``(M,)``
    are stable track identities (the index of the human in the crowd), as a tracker gives.
    """

    positions: np.ndarray
    velocities: np.ndarray
    radii: np.ndarray
    ids: np.ndarray

    def __post_init__(self):
        m = len(self.positions)
        if not (len(self.velocities) == len(self.radii) == len(self.ids) == m):
            raise ValueError("HumanArrays fields must all have the same length")

    def __len__(self) -> int:
        return len(self.positions)

    @classmethod
    def empty(cls) -> HumanArrays:
        return cls(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=int))


@dataclass(frozen=True)
class StaticObstacles:
    """Static obstacles in the world frame: circles with ``centers`` ``(K, 2)`` and ``radii`` ``(K,)``.

    Circles are the only shape today; other shapes (polygons) are added as new fields so that
    code reading ``centers``/``radii`` keeps working.
    """

    centers: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    radii: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self):
        centers = _frozen(self.centers, (2,), "obstacle centers")
        radii = np.array(self.radii, dtype=float).reshape(-1)
        if len(radii) != len(centers):
            raise ValueError(f"{len(centers)} obstacle centers but {len(radii)} radii")
        if not np.all(np.isfinite(centers)) or not np.all(np.isfinite(radii)):
            raise ValueError("obstacle centers and radii must be finite")
        if np.any(radii <= 0):
            raise ValueError(f"obstacle radii must be positive, got {radii.tolist()}")
        radii.flags.writeable = False
        object.__setattr__(self, "centers", centers)
        object.__setattr__(self, "radii", radii)

    def __len__(self) -> int:
        return len(self.radii)


@dataclass(frozen=True)
class Observation:
    """Everything a planner gets at one decision: what a real robot would know, nothing more.

    ``time`` s; ``robot``; the sensed ``humans``; static ``obstacles``; ``dt`` s, the control period
    (the time until the next decision); ``sensing_range`` m, centre to centre: the humans beyond it
    are not in ``humans``; ``bounds`` ``(xmin, ymin, xmax, ymax)`` m, the extent of the known map
    the robot may move in, or None when the robot knows no map (planners then plan in a region
    around the robot, its goal and the obstacles, see :func:`planning_region`).
    """

    time: float
    robot: RobotState
    humans: HumanArrays
    obstacles: StaticObstacles
    dt: float
    sensing_range: float
    bounds: tuple[float, float, float, float] | None = None

    def __post_init__(self):
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"observation dt must be a positive number of seconds, got {self.dt!r}")
        if not self.sensing_range > 0:
            raise ValueError(f"observation sensing_range must be positive (m), got {self.sensing_range!r}")
        b = self.bounds
        if b is not None and not (len(b) == 4 and all(math.isfinite(v) for v in b) and b[0] < b[2] and b[1] < b[3]):
            raise ValueError(f"observation bounds must be (xmin, ymin, xmax, ymax) with min < max, got {b!r}")


def planning_region(obs: Observation, margin: float | None = None) -> tuple[float, float, float, float]:
    """``(xmin, ymin, xmax, ymax)`` m: where a planner may search for a path.

    The known map (``obs.bounds``) when there is one, grown to hold the robot and its goal if either
    lies outside it (by ``margin`` m around them); otherwise the box around the robot, its goal and
    the static obstacles, grown by ``margin`` m on every side. Default ``margin``: the sensing range,
    so a detour around an obstacle next to the straight line stays inside it.
    """
    pad = obs.sensing_range if margin is None else float(margin)
    ends = np.vstack([obs.robot.position, obs.robot.goal])
    if obs.bounds is not None:
        lo, hi = np.array(obs.bounds[:2], float), np.array(obs.bounds[2:], float)
        outside = np.any((ends < lo) | (ends > hi), axis=1)
        if outside.any():
            lo = np.minimum(lo, ends[outside].min(axis=0) - pad)
            hi = np.maximum(hi, ends[outside].max(axis=0) + pad)
        return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
    pts = [ends]
    if len(obs.obstacles):
        c, r = obs.obstacles.centers, obs.obstacles.radii[:, None]
        pts += [c - r, c + r]
    allp = np.vstack(pts)
    lo, hi = allp.min(axis=0) - pad, allp.max(axis=0) + pad
    return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
