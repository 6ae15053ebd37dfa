"""The checks of a scenario (:class:`~lrmpc.sim.scenario.ScenarioConfig` runs them when built):
every field's range, a replay crowd's settings, the robot's start and goal clear of the walls and
obstacles, and whether a generated crowd fits in the arena."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from lrmpc.sim.humans.walk_in import ENTRY_RULES
from lrmpc.sim.layouts import layout_problem

if TYPE_CHECKING:
    from lrmpc.sim.humans import ReplayConfig
    from lrmpc.sim.scenario import CrowdConfig, ScenarioConfig


class ScenarioError(ValueError):
    """A scenario name or file that cannot be used; the message names the offending field."""


def _require(cond: bool, message: str):
    if not cond:
        raise ScenarioError(message)


def _finite(*values) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


def validate_scenario(s: ScenarioConfig) -> None:
    """Check every field of a scenario; raise :class:`ScenarioError` naming the first bad one."""
    _validate_world_and_robot(s)
    _validate_crowd(s.crowd, s.walls)
    r, c = s.robot, s.crowd
    replay = c.model == "replay"
    lo, hi = c.n_humans
    _require(0 <= lo <= hi, f"crowd.n_humans must be a range (min, max) with 0 <= min <= max, got {c.n_humans}")
    for i, ob in enumerate(s.obstacles):
        _require(_finite(ob.radius) and ob.radius > 0, f"obstacles[{i}].radius must be positive, got {ob.radius}")
        _require(_finite(*ob.center), f"obstacles[{i}].center must be finite, got {ob.center}")
    for label, point in (("robot.start", r.start), ("robot.goal", r.goal)):
        if not (replay and c.replay.robot_layout == "sampled"):  # a sampled replay layout is drawn per episode
            _check_robot_point(s, label, point)
    if replay:
        _require(
            c.layout.kind == "uniform",
            f"crowd.layout.kind {c.layout.kind!r}: a replay crowd's layout is its recording (leave it uniform)",
        )
        return  # the recording decides how many humans there are
    _check_crowd_fits(s, hi)


def _validate_world_and_robot(s: ScenarioConfig) -> None:
    """The arena, the time step and limit, and the robot's numbers, start and goal."""
    w, h = s.arena_size
    _require(_finite(w, h) and w > 0 and h > 0, f"arena_size must be two positive numbers, got {s.arena_size}")
    _require(_finite(s.dt) and s.dt > 0, f"dt must be positive, got {s.dt}")
    _require(_finite(s.time_limit) and s.time_limit >= s.dt, f"time_limit must be >= dt, got {s.time_limit}")
    r = s.robot
    _require(_finite(r.radius) and r.radius > 0, f"robot.radius must be positive, got {r.radius}")
    _require(_finite(r.v_max) and r.v_max > 0, f"robot.v_max must be positive, got {r.v_max}")
    _require(
        _finite(r.sensing_range) and r.sensing_range > 0, f"robot.sensing_range must be positive, got {r.sensing_range}"
    )
    _require(
        _finite(r.goal_tolerance) and r.goal_tolerance > 0,
        f"robot.goal_tolerance must be positive, got {r.goal_tolerance}",
    )
    for label, point in (("robot.start", r.start), ("robot.goal", r.goal)):
        _require(_finite(*point), f"{label} must be finite, got {point}")


def _validate_crowd(c: CrowdConfig, walls) -> None:
    """The crowd's numbers, model and options (and ``walls``), and a replay crowd's recording."""
    _require(_finite(c.radius) and c.radius > 0, f"crowd.radius must be positive, got {c.radius}")
    _require(_finite(c.v_max) and c.v_max > 0, f"crowd.v_max must be positive, got {c.v_max}")
    _require(_finite(c.v_pref) and 0 < c.v_pref <= c.v_max, f"crowd.v_pref must be in (0, crowd.v_max], got {c.v_pref}")
    _require(_finite(c.clearance) and c.clearance >= 0, f"crowd.clearance must be >= 0, got {c.clearance}")
    _require(
        _finite(c.goal_tolerance) and c.goal_tolerance > 0,
        f"crowd.goal_tolerance must be positive, got {c.goal_tolerance}",
    )
    _require(c.model in ("sf", "orca", "replay"), f"crowd.model must be 'sf', 'orca' or 'replay', got {c.model!r}")
    _require(isinstance(c.reactive, bool), f"crowd.reactive must be true/false, got {c.reactive!r}")
    _require(isinstance(walls, bool), f"walls must be true/false, got {walls!r}")
    _require(c.at_goal in ("redraw", "stay"), f"crowd.at_goal must be 'redraw' or 'stay', got {c.at_goal!r}")
    at = c.orca.arrival_time
    _require(at is None or (_finite(at) and at > 0), f"crowd.orca.arrival_time must be positive or null, got {at!r}")
    _require(
        _finite(c.orca.radius_margin) and c.orca.radius_margin >= 0,
        f"crowd.orca.radius_margin must be >= 0, got {c.orca.radius_margin!r}",
    )
    if c.model == "replay":
        _require(isinstance(c.file, str) and bool(c.file), "crowd.file: a replay crowd needs the path of its recording")
        _validate_replay(c.replay)
        _require(
            c.aware == c.reactive,
            f"crowd.aware ({c.aware}) must equal crowd.reactive ({c.reactive}) for a replay crowd: "
            "replayed humans are unaware of the robot unless reactive",
        )
    else:
        _require(c.file is None, f"crowd.file is only read by crowd.model replay (model is {c.model!r})")


def _check_crowd_fits(s: ScenarioConfig, n_max: int) -> None:
    """A generated crowd of up to ``n_max`` humans can be placed: its layout's own check, and for a
    uniform layout a loose packing bound on the free area (discs at 2x their area)."""
    c = s.crowd
    problem = layout_problem(c.layout, n_max, c.radius)
    _require(problem is None, problem or "")
    if c.layout.kind != "uniform":
        return  # the layout places them (and says when it cannot)
    w, h = s.arena_size
    covered = obstacle_area_in_arena(s)
    free_area = max(w * h - covered - 2 * math.pi * (c.clearance + c.radius) ** 2, 0.0)
    needed = n_max * 2.0 * math.pi * (2 * c.radius) ** 2
    _require(
        needed <= free_area,
        f"crowd.n_humans max {n_max} does not fit in the {w:g} x {h:g} m arena with radius {c.radius} m: "
        f"needs about {needed:.0f} m^2, and {free_area:.0f} m^2 are free ({w * h:.0f} m^2 minus "
        f"{covered:.0f} m^2 of obstacles and the clearance around the robot's start and goal)",
    )


def _validate_replay(rc: ReplayConfig) -> None:
    _require(
        _finite(rc.frame_period) and rc.frame_period > 0,
        f"crowd.replay.frame_period must be positive, got {rc.frame_period}",
    )
    _require(
        rc.offset is None or (len(rc.offset) == 2 and _finite(*rc.offset)),
        f"crowd.replay.offset must be two numbers (dx, dy) or null, got {rc.offset}",
    )
    _require(
        rc.start_time is None or (_finite(rc.start_time) and rc.start_time >= 0),
        f"crowd.replay.start_time must be >= 0 s or null, got {rc.start_time!r}",
    )
    _require(
        rc.robot_layout in ("sampled", "given"),
        f"crowd.replay.robot_layout must be 'sampled' or 'given', got {rc.robot_layout!r}",
    )
    _require(
        _finite(rc.min_distance) and rc.min_distance > 0,
        f"crowd.replay.min_distance must be positive, got {rc.min_distance}",
    )
    _require(
        _finite(rc.edge_margin) and rc.edge_margin >= 0, f"crowd.replay.edge_margin must be >= 0, got {rc.edge_margin}"
    )
    _require(
        _finite(rc.flow_spread_deg) and 0 <= rc.flow_spread_deg <= 90,
        f"crowd.replay.flow_spread_deg must be in [0, 90], got {rc.flow_spread_deg}",
    )
    _require(
        rc.time_factor is None or (_finite(rc.time_factor) and rc.time_factor > 0),
        f"crowd.replay.time_factor must be positive or null, got {rc.time_factor!r}",
    )
    _require(
        _finite(rc.return_time) and rc.return_time > 0,
        f"crowd.replay.return_time must be positive, got {rc.return_time}",
    )
    _require(
        rc.entry in ENTRY_RULES,
        f"crowd.replay.entry must be {' or '.join(repr(r) for r in ENTRY_RULES)}, got {rc.entry!r}",
    )


def _check_robot_point(s: ScenarioConfig, label: str, point) -> None:
    """``point`` (the robot's start or goal) leaves the robot's body clear of the walls and every
    obstacle; the message gives the distance (m) from the robot's centre to the wall or obstacle edge."""
    r = s.robot
    x, y = point
    xmin, ymin, xmax, ymax = s.bounds
    to_wall = min(x - xmin, xmax - x, y - ymin, ymax - y)  # < 0: outside
    _require(
        to_wall >= 0,
        f"{label} {tuple(point)} lies outside the {s.arena_size[0]:g} x {s.arena_size[1]:g} m arena "
        f"(x in [{xmin:g}, {xmax:g}], y in [{ymin:g}, {ymax:g}]), {-to_wall:.2f} m beyond its wall",
    )
    _require(
        to_wall >= r.radius,
        f"{label} {tuple(point)} is {to_wall:.2f} m from the arena wall, closer than robot.radius {r.radius:g} m",
    )
    for i, ob in enumerate(s.obstacles):
        gap = math.hypot(x - ob.center[0], y - ob.center[1]) - ob.radius  # centre to the obstacle's edge
        where = f"obstacles[{i}] (center {tuple(ob.center)}, radius {ob.radius:g} m)"
        _require(gap >= 0, f"{label} {tuple(point)} lies inside {where}, {-gap:.2f} m from its edge")
        _require(
            gap >= r.radius,
            f"{label} {tuple(point)} is {gap:.2f} m from the edge of {where}, closer than robot.radius {r.radius:g} m",
        )


def obstacle_area_in_arena(s: ScenarioConfig, cells: int = 400) -> float:
    """The area (m^2) of the arena covered by the obstacles: overlaps counted once, parts outside
    the arena not at all; midpoint rule on ``cells`` x ``cells`` cells (error below 1% of the arena)."""
    if not s.obstacles:
        return 0.0
    import numpy as np

    xmin, ymin, xmax, ymax = s.bounds
    xs = xmin + (np.arange(cells) + 0.5) * (xmax - xmin) / cells
    ys = ymin + (np.arange(cells) + 0.5) * (ymax - ymin) / cells
    covered = np.zeros((cells, cells), bool)
    for ob in s.obstacles:
        dx2 = (xs - ob.center[0]) ** 2
        dy2 = (ys - ob.center[1]) ** 2
        covered |= dx2[:, None] + dy2[None, :] <= ob.radius**2
    return float(covered.mean() * (xmax - xmin) * (ymax - ymin))
