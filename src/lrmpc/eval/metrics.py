"""Per-episode metrics: the paper's (Sec. IV-D) and the Francis et al. 2025 guideline metrics.

:func:`episode_record` turns one :class:`~lrmpc.eval.episode.EpisodeTrace` into one flat,
JSON-serialisable dict (python ``int``/``float``/``str``/``None`` only; an undefined value is
``None``, never NaN or inf). Every threshold is a named constant of this module.

Notation: the trace has ``T`` steps of length ``dt`` and ``T + 1`` sampled instants ``t_k = k dt``,
``k = 0..T``. ``p_k`` / ``v_k`` are the robot's position / velocity at instant ``k`` (``v_k`` is the
velocity commanded for the step that ends at ``k``; ``v_0 = 0``, the robot starts at rest);
``q_k^i`` / ``u_k^i`` the same for human ``i``. The *surface distance* between the robot and
human ``i`` is the centre distance minus both radii, ``||p - q^i|| - r_robot - r_i`` (negative
when the bodies overlap). The *post-step instants* are ``k = 1..T``: the states that result from
the planner's ``T`` decisions (the instant ``k = 0`` is the scenario's initial placement, which no
planner has influenced yet).

Record fields
-------------
Identity: ``method``, ``scenario``, ``episode``, ``seed``, ``outcome`` (``success|collision|timeout``),
``collision_kind`` (``"human"|"obstacle"|None``), ``n_humans``, ``n_steps`` (``T``), ``dt``.

Paper (Sec. IV-D):

* ``time_s`` -- navigation time ``T_e = T dt`` (the episode's duration, whatever its outcome).
* ``path_length_m`` -- ``L_e = sum_k ||p_k - p_{k-1}||``, the length of the robot's polyline.
* ``zone_<z>_entered`` for each Hall zone ``z`` of :data:`ZONES` (``[low, high)`` metres of
  surface distance; an overlap, i.e. a negative surface distance, counts as *intimate*):
  the number of humans whose surface distance lay in ``z`` at one or more of the ``T``
  post-step instants. Summed over episodes and divided by the number of humans this is the
  paper's Zone Entry Ratio (:mod:`lrmpc.eval.aggregate`).
* ``zone_<z>_time`` -- ``sum_i T_{z,i} / T_i`` with ``T_i = T`` (every human exists for the whole
  episode) and ``T_{z,i}`` the number of the ``T`` post-step instants at which human ``i`` was in
  ``z``: the sum over humans of the fraction of that human's time steps spent in ``z``.
  Zones use the sampled instants (not swept) and count every human, sensed or not.

Safety and social:

* ``min_distance_m`` -- the minimum surface distance to any human over the episode, using the
  swept per-step minimum: for each step and human, the closest approach of the two centres with
  both moving linearly from instant ``k-1`` to ``k`` (the simulator's own collision test), minus
  both radii. ``None`` without humans.
* ``discomfort_frequency`` -- the share of the ``T`` steps whose swept surface distance (as for
  ``min_distance_m``) to some human is below :data:`DISCOMFORT_DIST_M`: CrowdNav's "frequency of
  being in danger" for one episode (CrowdNav pools the steps of all episodes; the summary here is
  the mean over episodes). ``0`` without humans or steps.
* ``min_ttc_s`` -- the minimum constant-velocity time to collision: at each post-step instant ``k``
  and for each human, the smallest ``t >= 0`` with ``||(q_k - p_k) + (u_k - v_k) t|| = r_robot + r_i``
  (``0`` if the bodies already overlap; no value if they never touch under constant velocities);
  the minimum over instants and humans, ``None`` if no pair was ever on a collision course.
* ``collision_human`` / ``collision_obstacle`` -- ``1`` if the episode ended in a collision with a
  human / a static obstacle, else ``0`` (the simulator ends an episode at its first collision).
* ``collision_warning_s`` -- for a collision with a human: how long the planner had seen that human,
  ``dt`` times the number of consecutive instants ``k <= T - 1`` (the observations of the last
  decisions, ending with the last one) at which it was within the sensing range (``visible``). The
  human is the one with the smallest swept surface distance in the last step. ``0`` when the last
  decision did not sense it; ``None`` for any other outcome.
* ``pop_ins`` -- the number of humans that *popped in*: first sensed (``visible``) at a post-step
  instant ``k >= 1`` deeper inside the sensing circle than they could have walked in that step:
  at a centre distance ``d_k`` from the robot below ``sensing_range - max(``:data:`POP_IN_MARGIN_M`
  ``, d_{k-1} - d_k)``, where ``d_{k-1} - d_k`` is the distance the human and the robot closed in
  that step (``0`` when the human was absent at ``k - 1``). A human who walks into the sensing
  circle is first sensed at most that closing distance inside it, however fast it walks; one sensed
  well inside appeared there (a recorded track that begins next to the robot,
  ``crowd.replay.entry: as-recorded``): a validity count of the crowd, not of the planner (any crowd
  model). The trace's ``visible`` is the simulator's, before any observation fault.
* ``collision_unwarned`` -- the collision-side view of the same event: ``1`` for a collision with a
  human who popped in (however long before: ``collision_warning_s`` says how long it was sensed)
  or whom no decision sensed (the human of ``collision_warning_s``; no planner can be asked to
  have seen it coming from beyond its sensor), else ``0``.

Path quality:

* ``shortest_path_m`` -- ``l``, the length of the shortest collision-free path from ``p_0`` to the
  goal region: the straight line when it clears every obstacle inflated by the robot radius;
  when the line crosses one inflated obstacle, the exact tangent-arc-tangent path around it;
  when it crosses several, the longest of those single-obstacle detours (a lower bound of the
  true shortest path). The goal tolerance is subtracted (the episode succeeds on reaching the
  goal disc), clipped at 0. Humans are ignored.
* ``path_efficiency`` -- ``l / max(L, l)`` in ``[0, 1]`` for a successful episode, ``None``
  otherwise (a path that did not reach the goal has no efficiency).
* ``spl`` -- Success weighted by Path Length, ``S l / max(L, l)`` with ``S = 1`` on success, else
  ``0`` (so a failed episode scores ``0``).

Motion smoothness (finite differences of the robot velocity):

* ``accel_mean_mps2`` / ``accel_max_mps2`` -- mean / max over ``k = 1..T`` of
  ``||a_k||`` with ``a_k = (v_k - v_{k-1}) / dt`` (``a_1`` includes the start from rest).
* ``jerk_mean_mps3`` / ``jerk_max_mps3`` -- mean / max over ``k = 2..T`` of ``||j_k||`` with
  ``j_k = (a_k - a_{k-1}) / dt``; ``None`` when ``T < 2``.

Progress:

* ``stalled_time_s`` -- ``dt`` times the number of post-step instants with robot speed
  ``||v_k|| <`` :data:`STALL_SPEED_MPS`.
* ``failure_to_progress`` -- ``1`` if for some window of :data:`PROGRESS_WINDOW_S` seconds
  (``W = round(PROGRESS_WINDOW_S / dt)`` steps, ``k`` from ``0`` to ``T - W``) the distance to the
  goal decreased by less than :data:`PROGRESS_MIN_M` (``d_k - d_{k+W} < PROGRESS_MIN_M``), else
  ``0``; episodes shorter than one window score ``0``.

Planner:

* ``epistemic_rejection`` -- the mean over decisions of the share of candidates the epistemic
  (Jensen-Renyi) filter rejected; ``None`` for planners without one.
* ``stall_recoveries`` -- how often the risk-guided planners' progress check started a recovery;
  ``None`` for other planners.
* ``decision_ms_median`` / ``decision_ms_p95`` / ``decision_ms_max`` -- median, 95th percentile
  (linear interpolation) and maximum of the per-step wall time of ``act`` in ms (wall-time
  dependent: see :data:`TIMING_FIELDS`).
* ``n_fallbacks`` -- the number of steps at which the planner reported a fallback decision, and
  by the reason the planner gave: ``n_fallbacks_mpc`` (the MPC fell back on its shifted plan or
  braked: reasons ``mpc-shifted``, ``mpc-brake``), ``n_fallbacks_filter`` (no candidate passed the
  learned risk's uncertainty filters: reasons ``filter-*``); the rest (the guard's, a planner's own)
  is the difference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lrmpc.eval.episode import EpisodeTrace
from lrmpc.sim.geometry import swept_min_distance

#: Hall's proxemic zones: name -> ``[low, high)`` metres of surface distance (paper Sec. IV-D).
ZONES: dict[str, tuple[float, float]] = {
    "intimate": (0.0, 0.45),
    "personal": (0.45, 1.2),
    "social": (1.2, 3.6),
    "public": (3.6, 7.6),
}
ZONE_NAMES: tuple[str, ...] = tuple(ZONES)

#: Robot speed (m/s) below which a post-step instant counts as stalled (10% of the paper's 1 m/s v_max).
STALL_SPEED_MPS = 0.1
#: Length (s) of the sliding window of the failure-to-progress test.
PROGRESS_WINDOW_S = 10.0
#: Minimum decrease (m) of the goal distance required within every such window.
PROGRESS_MIN_M = 0.5
#: A human first sensed after the first step more than this (m), and more than the distance it closed
#: in that step, inside the sensing range popped in (``pop_ins``).
POP_IN_MARGIN_M = 1.0
#: Surface distance (m) below which a step counts as discomfort (CrowdNav's ``discomfort_dist``).
DISCOMFORT_DIST_M = 0.2
#: Percentile reported as ``decision_ms_p95``.
DECISION_PERCENTILE = 95.0

#: Record keys that depend on wall time: ignore them when comparing two runs of the same episodes.
DECISION_TIME_FIELDS: tuple[str, ...] = ("decision_ms_median", "decision_ms_p95", "decision_ms_max")
#: (``n_over_budget`` is added to each benchmark record by :mod:`lrmpc.eval.runner`.)
TIMING_FIELDS: tuple[str, ...] = (*DECISION_TIME_FIELDS, "n_over_budget")
#: The keys that identify one episode of a benchmark run.
RECORD_KEY: tuple[str, ...] = ("method", "scenario", "episode")


@dataclass(frozen=True)
class Metric:
    """A per-episode record field (computed by :func:`episode_record`) declared once: how
    :mod:`lrmpc.eval.aggregate` reduces it over a cell's episodes and how :mod:`lrmpc.eval.report`
    shows it.

    ``reduce``: ``"mean"`` (summary field ``<field>_mean``, the mean over the episodes where the
    value is defined), ``"median"``, ``"max"`` or ``"sum"`` (summary field ``<field>``). ``optional``: the
    value can be ``None`` in a record; the summary also carries ``<field>_n``, the number of
    episodes where it was defined. ``column``: the report column's title (None: no column of its
    own); ``joins``: shown in the previous metric's column as ``a / b``. ``digits`` and ``scale``
    (100 for a rate shown in %) format the value."""

    field: str
    reduce: str = "mean"
    column: str | None = None
    digits: int = 2
    scale: float = 1.0
    optional: bool = False
    joins: bool = False

    @property
    def summary_field(self) -> str:
        return f"{self.field}_mean" if self.reduce == "mean" else self.field


#: Every metric beyond the paper's T, L and zone ratios, in report column order.
METRICS: tuple[Metric, ...] = (
    Metric("collision_human", column="Human coll. (%)", digits=1, scale=100.0),
    Metric("collision_obstacle", column="Obst. coll. (%)", digits=1, scale=100.0),
    Metric("collision_unwarned", column="Unwarned coll. (%)", digits=1, scale=100.0),
    Metric("pop_ins", reduce="sum", column="Pop-ins", digits=0),
    Metric("collision_warning_s", optional=True),
    Metric("min_distance_m", column="Min dist (m)", optional=True),
    Metric("min_ttc_s", column="Min TTC (s)", optional=True),
    Metric("discomfort_frequency", digits=3),
    Metric("path_efficiency", column="Path eff.", digits=3, optional=True),
    Metric("spl", column="SPL", digits=3),
    Metric("accel_mean_mps2", column="Acc. mean/max (m/s²)"),
    Metric("accel_max_mps2", joins=True),
    Metric("jerk_mean_mps3", column="Jerk mean/max (m/s³)", optional=True),
    Metric("jerk_max_mps3", optional=True, joins=True),
    Metric("stalled_time_s", column="Stalled (s)"),
    Metric("failure_to_progress", column="No progress (%)", digits=1, scale=100.0),
    Metric("n_fallbacks", column="Fallbacks all/MPC/filter"),
    Metric("n_fallbacks_mpc", joins=True),
    Metric("n_fallbacks_filter", joins=True),
    Metric("epistemic_rejection", column="Epist. rejected (%)", digits=1, scale=100.0, optional=True),
    Metric("stall_recoveries", column="Stall recoveries", optional=True),
    Metric("decision_ms_median", reduce="median", column="Decision ms med/p95"),
    Metric("decision_ms_p95", reduce="median", joins=True),
    Metric("decision_ms_max", reduce="max"),
)


def _num(x) -> float | None:
    """A python float, or None for NaN/inf/None."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def surface_distances(trace: EpisodeTrace) -> np.ndarray:
    """Surface distance robot-human ``(T+1, N)`` at every sampled instant (centre distance minus both radii)."""
    rel = trace.human_positions - trace.robot_positions[:, None, :]
    return np.linalg.norm(rel, axis=-1) - trace.robot_radius - np.asarray(trace.human_radii, float)[None, :]


def zone_masks(surface: np.ndarray) -> dict[str, np.ndarray]:
    """Boolean masks (same shape as ``surface``) of each zone; an overlap (negative) counts as intimate."""
    masks = {}
    for name, (low, high) in ZONES.items():
        lower = surface >= low if name != "intimate" else np.ones_like(surface, dtype=bool)
        masks[name] = lower & (surface < high)
    return masks


def zone_stats(trace: EpisodeTrace) -> dict[str, float | int]:
    """``zone_<z>_entered`` and ``zone_<z>_time`` over the ``T`` post-step instants (see module docstring)."""
    post = surface_distances(trace)[1:]  # (T, N)
    out: dict[str, float | int] = {}
    n_steps = post.shape[0]
    for name, mask in zone_masks(post).items():
        out[f"zone_{name}_entered"] = int(mask.any(axis=0).sum()) if n_steps else 0
        out[f"zone_{name}_time"] = float((mask.sum(axis=0) / n_steps).sum()) if n_steps else 0.0
    return out


def swept_surface_distances(trace: EpisodeTrace) -> np.ndarray:
    """Swept surface distance ``(T, N)`` robot-human per step (NaN for an absent replayed human)."""
    rel = trace.human_positions - trace.robot_positions[:, None, :]  # (T+1, N, 2)
    centre = swept_min_distance(rel[:-1], rel[1:])  # (T, N)
    return centre - trace.robot_radius - np.asarray(trace.human_radii, float)[None, :]


def min_surface_distance(trace: EpisodeTrace) -> float | None:
    """Minimum swept surface distance to any human over all steps (``None`` without humans or steps)."""
    if trace.n_humans == 0 or len(trace.robot_positions) < 2:
        return None
    surface = swept_surface_distances(trace)
    return float(np.fmin.reduce(surface, axis=None, initial=np.inf))  # NaN: an absent (replayed) human


def discomfort_frequency(trace: EpisodeTrace) -> float:
    """Share of the steps with a swept surface distance below :data:`DISCOMFORT_DIST_M` to some human."""
    if trace.n_humans == 0 or len(trace.robot_positions) < 2:
        return 0.0
    surface = np.nan_to_num(swept_surface_distances(trace), nan=np.inf)
    return float(np.mean(surface.min(axis=1) < DISCOMFORT_DIST_M))


def human_hit(trace: EpisodeTrace) -> int | None:
    """The index of the human of a collision with a human (the smallest swept surface distance in
    the last step), ``None`` unless the episode ended in one."""
    if trace.outcome != "collision" or trace.collision_kind != "human" or trace.n_steps < 1 or trace.n_humans == 0:
        return None
    rel = trace.human_positions[-2:] - trace.robot_positions[-2:, None, :]  # (2, N, 2): the last step
    surface = swept_min_distance(rel[0], rel[1]) - trace.robot_radius - np.asarray(trace.human_radii, float)
    return int(np.argmin(np.where(np.isnan(surface), np.inf, surface)))  # NaN: absent (replayed) humans


def _robot_distance(trace: EpisodeTrace, instants: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """``(N,)`` m: human ``columns[i]``'s centre distance from the robot at ``instants[i]`` (NaN: absent)."""
    gap = trace.human_positions[instants, columns] - trace.robot_positions[instants]
    return np.hypot(gap[:, 0], gap[:, 1])


def popped_in(trace: EpisodeTrace) -> np.ndarray:
    """``(N,)`` bool: the humans that popped in (``pop_ins``, module docstring)."""
    visible = np.asarray(trace.visible, bool)
    if visible.size == 0:
        return np.zeros(visible.shape[1] if visible.ndim == 2 else 0, bool)
    first = np.argmax(visible, axis=0)  # (N,) the first sensed instant (0 if never: masked below)
    columns = np.arange(visible.shape[1])
    distance = _robot_distance(trace, first, columns)
    before = _robot_distance(trace, np.maximum(first - 1, 0), columns)
    closed = np.where(np.isnan(before), 0.0, before - distance)  # absent the instant before: nothing closed
    limit = trace.scenario.robot.sensing_range - np.maximum(POP_IN_MARGIN_M, closed)
    return visible.any(axis=0) & (first >= 1) & (distance < limit)


def collision_warning(trace: EpisodeTrace) -> float | None:
    """``collision_warning_s`` (module docstring): seconds the human hit had been sensed before the
    collision, ``None`` unless the episode ended in a collision with a human."""
    hit = human_hit(trace)
    if hit is None:
        return None
    seen = np.asarray(trace.visible, bool)[: trace.n_steps, hit][::-1]  # instants T-1, T-2, ..., 0
    run = int(np.argmin(seen)) if not seen.all() else len(seen)
    return float(run * trace.dt)


def time_to_collision(rel_pos: np.ndarray, rel_vel: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Constant-velocity time to collision ``(...,)``: smallest ``t >= 0`` with ``||rel_pos + rel_vel t|| = radius``.

    ``rel_pos``/``rel_vel`` ``(..., 2)`` are the other body's offset and velocity relative to the
    robot, ``radius`` ``(...,)`` the sum of both radii. ``0`` where the bodies already overlap,
    ``inf`` where they never touch.
    """
    rel_pos, rel_vel = np.asarray(rel_pos, float), np.asarray(rel_vel, float)
    c = np.einsum("...i,...i->...", rel_pos, rel_pos) - np.asarray(radius, float) ** 2
    b = np.einsum("...i,...i->...", rel_pos, rel_vel)
    a = np.einsum("...i,...i->...", rel_vel, rel_vel)
    disc = b * b - a * c
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
    approaching = (a > 0) & (disc >= 0) & (b < 0)
    ttc = np.where(approaching, t, np.inf)
    return np.where(c <= 0, 0.0, ttc)


def min_ttc(trace: EpisodeTrace) -> float | None:
    """Minimum constant-velocity TTC over the post-step instants and all humans (``None`` if never finite)."""
    if trace.n_humans == 0 or len(trace.robot_positions) < 2:
        return None
    rel_pos = trace.human_positions[1:] - trace.robot_positions[1:, None, :]
    rel_vel = trace.human_velocities[1:] - trace.robot_velocities[1:, None, :]
    radius = trace.robot_radius + np.asarray(trace.human_radii, float)[None, :]
    return _num(np.fmin.reduce(time_to_collision(rel_pos, rel_vel, radius), axis=None, initial=np.inf))


def _blocked_detour(start: np.ndarray, goal: np.ndarray, center: np.ndarray, radius: float) -> float:
    """Shortest path length from ``start`` to ``goal`` around one disc (straight if the segment clears it)."""
    seg = goal - start
    seg_len = float(np.linalg.norm(seg))
    straight = seg_len
    if seg_len == 0.0:
        return 0.0
    s = float(np.clip(np.dot(center - start, seg) / seg_len**2, 0.0, 1.0))
    if np.linalg.norm(start + s * seg - center) >= radius:
        return straight
    d1, d2 = float(np.linalg.norm(start - center)), float(np.linalg.norm(goal - center))
    if d1 <= radius or d2 <= radius:  # an end point inside the obstacle: no free path; keep the straight line
        return straight
    cos_between = float(np.dot(start - center, goal - center) / (d1 * d2))
    between = math.acos(max(-1.0, min(1.0, cos_between)))
    arc = between - math.acos(radius / d1) - math.acos(radius / d2)
    tangents = math.sqrt(d1 * d1 - radius * radius) + math.sqrt(d2 * d2 - radius * radius)
    return tangents + radius * max(arc, 0.0)


def shortest_path_length(trace: EpisodeTrace) -> float:
    """``l``: shortest path from the start to the goal disc around the robot-inflated obstacles (see module docstring)."""
    start, goal = np.asarray(trace.robot_positions[0], float), np.asarray(trace.robot_goal, float)
    length = float(np.linalg.norm(goal - start))
    for center, radius in zip(
        np.asarray(trace.obstacle_centers, float).reshape(-1, 2),
        np.asarray(trace.obstacle_radii, float).reshape(-1),
        strict=True,
    ):
        length = max(length, _blocked_detour(start, goal, center, float(radius) + trace.robot_radius))
    return max(length - float(trace.scenario.robot.goal_tolerance), 0.0)


def smoothness(trace: EpisodeTrace) -> dict[str, float | None]:
    """Mean/max acceleration and jerk norms from finite differences of the robot velocity."""
    acc = np.diff(np.asarray(trace.robot_velocities, float), axis=0) / trace.dt  # (T, 2)
    jerk = np.diff(acc, axis=0) / trace.dt  # (T-1, 2)
    a, j = np.linalg.norm(acc, axis=1), np.linalg.norm(jerk, axis=1)
    return {
        "accel_mean_mps2": _num(a.mean()) if len(a) else None,
        "accel_max_mps2": _num(a.max()) if len(a) else None,
        "jerk_mean_mps3": _num(j.mean()) if len(j) else None,
        "jerk_max_mps3": _num(j.max()) if len(j) else None,
    }


def stalled_time(trace: EpisodeTrace) -> float:
    """Seconds at the post-step instants with robot speed below :data:`STALL_SPEED_MPS`."""
    speed = np.linalg.norm(np.asarray(trace.robot_velocities, float)[1:], axis=1)
    return float(np.count_nonzero(speed < STALL_SPEED_MPS) * trace.dt)


def failure_to_progress(trace: EpisodeTrace) -> int:
    """``1`` if the goal distance fell by less than :data:`PROGRESS_MIN_M` over some :data:`PROGRESS_WINDOW_S` window."""
    window = int(round(PROGRESS_WINDOW_S / trace.dt))
    d = np.linalg.norm(np.asarray(trace.robot_positions, float) - np.asarray(trace.robot_goal, float), axis=1)
    if window < 1 or len(d) <= window:
        return 0
    return int(np.any(d[:-window] - d[window:] < PROGRESS_MIN_M))


def decision_stats(trace: EpisodeTrace) -> dict[str, float | None]:
    """Median, p95 and max of the per-step decision time (ms)."""
    ms = np.asarray(trace.decision_ms, float)
    if len(ms) == 0:
        return dict.fromkeys(TIMING_FIELDS)
    return {
        "decision_ms_median": _num(np.median(ms)),
        "decision_ms_p95": _num(np.percentile(ms, DECISION_PERCENTILE)),
        "decision_ms_max": _num(ms.max()),
    }


def fallback_counts(trace: EpisodeTrace) -> dict[str, int]:
    """Fallback steps by the planner's reason (module docstring: ``n_fallbacks_mpc``,
    ``n_fallbacks_filter``)."""
    reasons = [r for r in trace.fallback_reasons if r]
    return {
        "n_fallbacks_mpc": sum(r.startswith("mpc-") for r in reasons),
        "n_fallbacks_filter": sum(r.startswith("filter-") for r in reasons),
    }


def risk_stats(trace: EpisodeTrace) -> dict[str, float | int | None]:
    """What the risk-guided planners report per decision, over the episode: the mean share of
    candidates the epistemic filter rejected (``epistemic_rejection``, None for planners without
    one) and the number of stall recoveries of the progress check (``stall_recoveries``, None for
    planners without one)."""
    steps = [s for s in trace.risk_stats if s]
    rejected = [s["epistemic_rejected"] for s in steps if "epistemic_rejected" in s]
    recoveries = [s["stall_recoveries"] for s in steps if "stall_recoveries" in s]
    return {
        "epistemic_rejection": _num(np.mean(rejected)) if rejected else None,
        "stall_recoveries": int(max(recoveries)) if recoveries else None,
    }


def episode_record(trace: EpisodeTrace) -> dict:
    """One flat JSON-serialisable record of the episode (every field is defined in the module docstring)."""
    path_length = float(np.linalg.norm(np.diff(np.asarray(trace.robot_positions, float), axis=0), axis=1).sum())
    shortest = shortest_path_length(trace)
    success = trace.outcome == "success"
    efficiency = shortest / max(path_length, shortest) if max(path_length, shortest) > 0 else 1.0
    warning = collision_warning(trace)
    pop_in = popped_in(trace)
    hit = human_hit(trace)
    record: dict = {
        "method": str(trace.method),
        "scenario": str(trace.scenario.name),
        "episode": int(trace.episode),
        "seed": int(trace.seed),
        "outcome": str(trace.outcome),
        "collision_kind": None if trace.collision_kind is None else str(trace.collision_kind),
        "n_humans": int(trace.n_humans),
        "n_steps": int(trace.n_steps),
        "dt": float(trace.dt),
        "time_s": float(trace.time_s),
        "path_length_m": path_length,
        **zone_stats(trace),
        "min_distance_m": _num(min_surface_distance(trace)),
        "min_ttc_s": min_ttc(trace),
        "discomfort_frequency": discomfort_frequency(trace),
        "collision_human": int(trace.outcome == "collision" and trace.collision_kind == "human"),
        "collision_obstacle": int(trace.outcome == "collision" and trace.collision_kind == "obstacle"),
        "collision_warning_s": warning,
        "collision_unwarned": int(hit is not None and (bool(pop_in[hit]) or warning == 0.0)),
        "pop_ins": int(np.count_nonzero(pop_in)),
        "shortest_path_m": shortest,
        "path_efficiency": float(efficiency) if success else None,
        "spl": float(efficiency) if success else 0.0,
        **smoothness(trace),
        "stalled_time_s": stalled_time(trace),
        "failure_to_progress": failure_to_progress(trace),
        **decision_stats(trace),
        "n_fallbacks": int(np.count_nonzero(trace.fallbacks)),
        **fallback_counts(trace),
        **risk_stats(trace),
    }
    if trace.privileged:  # the planner knew the humans' true future (lrmpc.planning.oracle)
        record["privileged"] = True
    return record
