"""Recorded crowds (ETH/UCY-style ``frame ped_id x y`` files) replayed in the simulator.

**Recording.** A text file with one row per (frame, pedestrian): ``frame_id ped_id x y``
(whitespace-separated, positions in metres in the scene's world frame). Frame ids are divided by
the smallest difference between two consecutive ids of the file (10 in the ETH/UCY files); one
such step is ``frame_period`` seconds (0.4 s: 2.5 Hz). A pedestrian exists from its first to its
last recorded frame. :func:`load_recording` checks every row and raises :class:`RecordingError`
with one line naming the file and the row.

**Resampling.** Each track is resampled at the simulator's ``dt`` with a piecewise-cubic Hermite
curve through every recorded point, with finite-difference (Catmull-Rom) tangents
``m_k = (p_{k+1} - p_{k-1}) / (t_{k+1} - t_{k-1})`` (one-sided at a track's two ends): positions are
C1, pass through the recorded points, and the velocities are the curve's exact derivative. A
linear walk is reproduced exactly; between four equally spaced points the midpoint of the middle
interval is ``(-p_0 + 9 p_1 + 9 p_2 - p_3) / 16``.

**In the simulator** (:class:`ReplayCrowd`, built by :class:`~lrmpc.sim.simulator.CrowdSim` for
``crowd.model: replay``): every pedestrian whose recorded track overlaps the episode's window is
one human. Before its first and after its last frame (``crowd.replay.entry``,
:mod:`lrmpc.sim.humans.walk_in`): ``walk-in`` (default) walks it in and out at its end
velocities, or keeps it standing at its end position, over the whole episode grid;
``as-recorded`` leaves its position and velocity NaN (it is absent: never sensed, never collided
with; the step in which it appears or leaves is not swept). The scene is translated by
``crowd.replay.offset`` (by default the centre of the recording's extent, so that the arena
``arena_size`` centred at the origin is the scene's extent).

**Unaware** (``crowd.reactive: false``, default): humans follow the recording exactly, whatever
the robot does. **Reactive** (``crowd.reactive: true``): human ``i`` at ``x_i = r_i(t) + e_i`` keeps
a deviation ``e_i`` from its recorded position ``r_i(t)``, driven by the social-force repulsion of
the robot (the agent term of :mod:`lrmpc.sim.humans.social_force` with ``crowd.social_force``'s
``A, B, lam, cutoff``, anisotropic in the human's heading) and pulled back to the recording by a
critically damped spring::

    de_i/dt = u_i,    du_i/dt = a_rep,i(x, v) - 2 w u_i - w^2 e_i,     w = 2 / return_time,

integrated semi-implicitly (``u`` first, then ``e``) over each ``dt``. Far from the robot
(``a_rep = 0``) a zero deviation stays zero, so the recording is replayed exactly; a human that
appears starts on its recording. Humans do not react to each other (the recording already holds
their mutual avoidance) nor to the arena's edges, and their speed is not clipped.

**Episodes** (:func:`sample_episode`, a pure function of the recording, the scenario and the
layout random stream of ``(seed, episode)``, so the same on every machine): unless the scenario
gives them (``crowd.replay.robot_layout: given``), the robot crosses the scene on a straight chord
through a recorded pedestrian position (drawn uniformly over all rows of the file) at an angle of
``90 deg +- flow_spread_deg`` to the main flow (the principal axis of all recorded velocities),
from one side of the arena shrunk by ``edge_margin`` to the other; the chord must be at least
``min_distance`` m long. When 100 draws give no such chord (a scene narrower than ``min_distance``
across its flow, e.g. biwi_hotel), any angle is allowed. The time limit is
``time_factor * |goal - start| / v_max`` (the scenario's ``time_limit`` when ``time_factor`` is
None); the start time is drawn uniformly in ``[0, duration - time limit]`` (0 when the recording is
shorter) unless ``crowd.replay.start_time`` is given. A draw is rejected when a human is within
``crowd.clearance`` m of the robot's start at the start time under either entry rule (recorded, or
walked in or standing by ``walk-in``: the same draws whatever ``crowd.replay.entry`` says, so the
two rules give paired episodes), unless both the start time and the robot's start and goal are
given (nothing is drawn then). 200 draws at most.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lrmpc.sim.humans.walk_in import end_velocity, extend_track

#: attempts with the across-the-flow angle before any angle is allowed, and in all
_ACROSS_ATTEMPTS, _MAX_ATTEMPTS = 100, 200


class RecordingError(ValueError):
    """A recording that cannot be read; the message names the file and the row."""


@dataclass(frozen=True)
class ReplayConfig:
    """Replay settings (``crowd.replay``); lengths m, times s.

    ``frame_period``: seconds between consecutive frames (0.4 s = 2.5 Hz, the ETH/UCY time base).
    ``offset`` (dx, dy): added to every recorded position (None: minus the centre of the
    recording's extent; the loader resolves it). ``start_time``: where the episode starts in the
    recording (None: drawn per episode). ``robot_layout``: ``"sampled"`` (start and goal drawn
    per episode, see the module docstring) or ``"given"`` (``robot.start`` / ``robot.goal``, in the
    simulator's frame, i.e. after the offset). ``min_distance``, ``edge_margin``,
    ``flow_spread_deg``, ``time_factor``: the episode rules of the module docstring.
    ``return_time``: how fast a reactive human returns to its recorded path (``w = 2 / return_time``).
    ``entry``: ``"walk-in"`` or ``"as-recorded"``, how pedestrians enter and leave
    (:mod:`lrmpc.sim.humans.walk_in`).
    """

    frame_period: float = 0.4
    offset: tuple[float, float] | None = None
    start_time: float | None = None
    robot_layout: str = "sampled"
    min_distance: float = 8.0
    edge_margin: float = 1.0
    flow_spread_deg: float = 30.0
    time_factor: float | None = 3.0
    return_time: float = 1.0
    entry: str = "walk-in"

    def __post_init__(self):
        if self.offset is not None:
            object.__setattr__(self, "offset", tuple(float(v) for v in self.offset))


@dataclass(frozen=True)
class Recording:
    """A loaded recording in its own frame: per pedestrian ``ids[i]``, ``times[i]`` ``(n_i,)`` s
    (from the file's first frame) and ``points[i]`` ``(n_i, 2)`` m. ``duration`` s; ``extent``
    ``(xmin, ymin, xmax, ymax)``; ``flow_axis`` (2,) unit principal axis of the recorded velocities;
    ``all_points`` ``(R, 2)`` every row's position; ``end_velocities[i]`` ``(2, 2)`` m/s the
    velocity at the first and at the last samples of track ``i``
    (:func:`lrmpc.sim.humans.walk_in.end_velocity`)."""

    path: str
    ids: tuple
    times: tuple
    points: tuple
    duration: float
    extent: tuple[float, float, float, float]
    flow_axis: np.ndarray
    all_points: np.ndarray
    end_velocities: tuple = ()

    @property
    def center(self) -> tuple[float, float]:
        x0, y0, x1, y1 = self.extent
        return ((x0 + x1) / 2, (y0 + y1) / 2)


def _parse(path: Path) -> np.ndarray:
    rows = []
    try:
        lines = path.read_text().splitlines()
    except UnicodeDecodeError as exc:
        raise RecordingError(f"{path}: not a text file ({exc.reason})") from exc
    for number, line in enumerate(lines, 1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        fields = text.split()
        if len(fields) != 4:
            raise RecordingError(f"{path}, row {number}: expected 4 values 'frame ped_id x y', got {len(fields)}")
        try:
            values = [float(v) for v in fields]
        except ValueError:
            raise RecordingError(f"{path}, row {number}: not a number in {text!r}") from None
        if not all(math.isfinite(v) for v in values):
            raise RecordingError(f"{path}, row {number}: non-finite value in {text!r}")
        if values[0] != round(values[0]) or values[1] != round(values[1]):
            raise RecordingError(f"{path}, row {number}: frame and ped_id must be integers, got {text!r}")
        rows.append(values)
    if not rows:
        raise RecordingError(f"{path}: no rows (expected 'frame ped_id x y' lines)")
    data = np.array(rows)
    seen = {}
    for i, (f, p) in enumerate(data[:, :2].astype(np.int64)):
        key = (int(f), int(p))
        if key in seen:
            raise RecordingError(f"{path}, row {_row_number(lines, i)}: pedestrian {p} appears twice in frame {f}")
        seen[key] = i
    return data


def _row_number(lines: list[str], data_index: int) -> int:
    """The 1-based line number of the ``data_index``-th data row."""
    k = -1
    for number, line in enumerate(lines, 1):
        text = line.strip()
        if text and not text.startswith("#"):
            k += 1
            if k == data_index:
                return number
    return len(lines)


@functools.lru_cache(maxsize=16)
def _load_cached(path: str, mtime_ns: int, frame_period: float) -> Recording:
    data = _parse(Path(path))
    frames = data[:, 0]
    unique = np.unique(frames)
    if len(unique) < 2:
        raise RecordingError(f"{path}: {len(data)} row(s) in one frame; a replayed crowd needs at least two frames")
    step = float(np.diff(unique).min())
    t = (frames - unique[0]) / step * frame_period
    ids, times, points, vel = [], [], [], []
    for pid in np.unique(data[:, 1]):
        rows = np.flatnonzero(data[:, 1] == pid)
        order = rows[np.argsort(t[rows], kind="stable")]
        ti, pi = t[order], data[order, 2:4]
        ids.append(int(pid))
        times.append(ti)
        points.append(pi)
        if len(ti) > 1:
            vel.append(np.diff(pi, axis=0) / np.diff(ti)[:, None])
    v = np.concatenate(vel) if vel else np.zeros((0, 2))
    if len(v):
        eigval, eigvec = np.linalg.eigh(v.T @ v)
        axis = eigvec[:, int(np.argmax(eigval))]
    else:
        axis = np.array([1.0, 0.0])
    xy = data[:, 2:4]
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    return Recording(
        path=path,
        ids=tuple(ids),
        times=tuple(times),
        points=tuple(points),
        duration=float(t.max()),
        extent=(float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])),
        flow_axis=axis,
        all_points=xy.copy(),
        end_velocities=tuple(
            np.stack([end_velocity(ti, pi, "first"), end_velocity(ti, pi, "last")]) for ti, pi in zip(times, points)
        ),
    )


def load_recording(path: str | os.PathLike, frame_period: float = 0.4) -> Recording:
    """Read and check a ``frame ped_id x y`` file (cached per process while the file is unchanged)."""
    p = Path(path)
    if not p.is_file():
        raise RecordingError(f"recording not found: {p}")
    if not (math.isfinite(frame_period) and frame_period > 0):
        raise RecordingError(f"frame_period must be a positive number of seconds, got {frame_period!r}")
    return _load_cached(str(p.resolve()), p.stat().st_mtime_ns, float(frame_period))


# ---------------------------------------------------------------------- resampling
def hermite_tangents(times: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Catmull-Rom tangents ``(n, 2)`` (m/s) at the knots: central differences inside, one-sided at the ends."""
    n = len(times)
    m = np.zeros_like(points, dtype=float)
    if n < 2:
        return m
    m[1:-1] = (points[2:] - points[:-2]) / (times[2:] - times[:-2])[:, None]
    m[0] = (points[1] - points[0]) / (times[1] - times[0])
    m[-1] = (points[-1] - points[-2]) / (times[-1] - times[-2])
    return m


def resample_track(times: np.ndarray, points: np.ndarray, query: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities ``(Q, 2)`` of one track at the ``query`` times ``(Q,)`` s (cubic
    Hermite with :func:`hermite_tangents`); NaN outside ``[times[0], times[-1]]``."""
    times, points, query = np.asarray(times, float), np.asarray(points, float), np.asarray(query, float)
    pos = np.full((len(query), 2), np.nan)
    vel = np.full((len(query), 2), np.nan)
    inside = (query >= times[0] - 1e-9) & (query <= times[-1] + 1e-9)
    if len(times) == 1:
        pos[inside], vel[inside] = points[0], 0.0
        return pos, vel
    q = np.clip(query[inside], times[0], times[-1])
    k = np.clip(np.searchsorted(times, q, side="right") - 1, 0, len(times) - 2)
    h = (times[k + 1] - times[k])[:, None]
    s = (q[:, None] - times[k][:, None]) / h
    m = hermite_tangents(times, points)
    p0, p1, m0, m1 = points[k], points[k + 1], m[k] * h, m[k + 1] * h
    s2, s3 = s * s, s * s * s
    pos[inside] = (2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * m0 + (-2 * s3 + 3 * s2) * p1 + (s3 - s2) * m1
    vel[inside] = (
        (6 * s2 - 6 * s) * p0 + (3 * s2 - 4 * s + 1) * m0 + (-6 * s2 + 6 * s) * p1 + (3 * s2 - 2 * s) * m1
    ) / h
    return pos, vel


# ---------------------------------------------------------------------- episodes
@dataclass(frozen=True)
class ReplayEpisode:
    """One episode of a scene: ``start_time`` s into the recording, robot ``start`` / ``goal`` (2,)
    in the simulator's frame, ``time_limit`` s."""

    start_time: float
    start: tuple[float, float]
    goal: tuple[float, float]
    time_limit: float


def _chord(center, direction, box) -> tuple[np.ndarray, np.ndarray] | None:
    """The two ends of the line ``center + s direction`` clipped to ``box`` (xmin, ymin, xmax, ymax)."""
    lo, hi = -np.inf, np.inf
    for axis in range(2):
        d, c = direction[axis], center[axis]
        a, b = box[axis], box[axis + 2]
        if abs(d) < 1e-12:
            if not a <= c <= b:
                return None
            continue
        s0, s1 = sorted(((a - c) / d, (b - c) / d))
        lo, hi = max(lo, s0), min(hi, s1)
    if not lo < hi:
        return None
    return center + lo * direction, center + hi * direction


def sample_episode(rec: Recording, scenario, rng: np.random.Generator) -> ReplayEpisode:
    """Episode rules of the module docstring; ``scenario`` a replay ``ScenarioConfig`` (resolved offset)."""
    cfg = scenario.crowd.replay
    r = scenario.robot
    offset = np.asarray(cfg.offset if cfg.offset is not None else (-rec.center[0], -rec.center[1]), float)
    w, h = scenario.arena_size
    m = cfg.edge_margin
    box = (-w / 2 + m, -h / 2 + m, w / 2 - m, h / 2 - m)
    flow = float(np.arctan2(rec.flow_axis[1], rec.flow_axis[0]))
    for attempt in range(_MAX_ATTEMPTS):
        if cfg.robot_layout == "given":
            start, goal = np.asarray(r.start, float), np.asarray(r.goal, float)
        else:
            spread = cfg.flow_spread_deg if attempt < _ACROSS_ATTEMPTS else 90.0
            angle = flow + np.pi / 2 + np.deg2rad(rng.uniform(-spread, spread)) + (np.pi if rng.random() < 0.5 else 0.0)
            center = rec.all_points[int(rng.integers(len(rec.all_points)))] + offset
            ends = _chord(center, np.array([np.cos(angle), np.sin(angle)]), box)
            if ends is None or np.linalg.norm(ends[1] - ends[0]) < cfg.min_distance:
                continue
            start, goal = ends
        distance = float(np.linalg.norm(goal - start))
        limit = (
            scenario.time_limit if cfg.time_factor is None else max(cfg.time_factor * distance / r.v_max, scenario.dt)
        )
        if cfg.start_time is not None:
            t0 = float(cfg.start_time)
        else:
            t0 = float(rng.uniform(0.0, max(rec.duration - limit, 0.0)))
        episode = ReplayEpisode(t0, (float(start[0]), float(start[1])), (float(goal[0]), float(goal[1])), float(limit))
        if cfg.robot_layout == "given" and cfg.start_time is not None:
            return episode  # nothing is drawn: the scenario's own episode, as given
        steps = int(round(limit / scenario.dt))
        # walk-in's humans at t0: those recorded then (as-recorded's) and those walked in or standing;
        # the same test under both entry rules, so that their episodes are paired
        humans = start_positions(rec, scenario, t0, steps, offset)
        if len(humans) and np.min(np.linalg.norm(humans - start, axis=1)) < scenario.crowd.clearance:
            continue
        return episode
    raise RecordingError(
        f"{rec.path}: no episode found in {_MAX_ATTEMPTS} draws (start/goal at least {cfg.min_distance} m apart "
        f"inside the arena shrunk by {cfg.edge_margin} m, no human within {scenario.crowd.clearance} m of the start)"
    )


# ---------------------------------------------------------------------- the crowd
def episode_tracks(
    rec: Recording, scenario, start_time: float, window_steps: int, k_total: int, entry: str, offset
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pedestrians of an episode on the grid ``start_time + k dt``, ``k = 0 .. k_total - 1``:
    ``ids`` ``(N,)`` and positions / velocities ``(k_total, N, 2)`` in the simulator's frame (the
    recording plus ``offset``). The pedestrians are those recorded at some time of the window
    ``[start_time, start_time + window_steps dt]``; outside their recording they follow ``entry``
    (:mod:`lrmpc.sim.humans.walk_in`; ``as-recorded``: NaN)."""
    grid = start_time + scenario.dt * np.arange(k_total)
    keep = _window_tracks(rec, start_time, start_time + scenario.dt * window_steps)
    positions = np.full((k_total, len(keep), 2), np.nan)
    velocities = np.full((k_total, len(keep), 2), np.nan)
    for j, i in enumerate(keep):
        positions[:, j], velocities[:, j] = resample_track(rec.times[i], rec.points[i], grid)
    offset = np.asarray(offset, float)
    if entry == "walk-in":
        centers, radii = _inflated_obstacles(scenario, offset)
        for j, i in enumerate(keep):
            extend_track(
                rec.times[i],
                rec.points[i],
                rec.end_velocities[i],
                grid,
                positions[:, j],
                velocities[:, j],
                centers,
                radii,
            )
    ids = np.array([rec.ids[i] for i in keep], dtype=np.int64)
    return ids, positions + offset, velocities


def _window_tracks(rec: Recording, start: float, end: float) -> list[int]:
    """Indices of the tracks recorded at some time of ``[start, end]`` s."""
    return [i for i, ti in enumerate(rec.times) if ti[-1] >= start - 1e-9 and ti[0] <= end + 1e-9]


def _inflated_obstacles(scenario, offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The static obstacles in the recording's frame, inflated by the humans' radius: ``(M, 2)``, ``(M,)`` m."""
    centers = np.array([o.center for o in scenario.obstacles], float).reshape(-1, 2) - offset
    return centers, np.array([o.radius for o in scenario.obstacles], float) + scenario.crowd.radius


def start_positions(rec: Recording, scenario, start_time: float, window_steps: int, offset) -> np.ndarray:
    """Walk-in's humans at ``start_time`` ``(N, 2)`` (simulator frame): step 0 of
    :func:`episode_tracks` with ``entry="walk-in"``, from only the grid steps it needs (a walked-in
    extension is marched from its first sample back to the start time)."""
    offset = np.asarray(offset, float)
    centers, radii = _inflated_obstacles(scenario, offset)
    grid = start_time + scenario.dt * np.arange(window_steps + 1)
    out = np.empty((0, 2))
    for i in _window_tracks(rec, start_time, grid[-1]):
        times, points = rec.times[i], rec.points[i]
        before = grid[grid < times[0] - 1e-9]
        if len(before) == 0:
            out = np.vstack([out, resample_track(times, points, grid[:1])[0]])
            continue
        pos, vel = np.full((len(before), 2), np.nan), np.full((len(before), 2), np.nan)
        extend_track(times, points, rec.end_velocities[i], before, pos, vel, centers, radii)
        out = np.vstack([out, pos[:1]])
    return out + offset


class ReplayCrowd:
    """The recorded humans of one episode, resampled on the simulator's time grid.

    The humans are the pedestrians recorded at some time of the episode's window
    ``[start_time, start_time + time_limit]``. ``positions`` / ``velocities`` ``(K, N, 2)`` on the grid
    ``start_time + k dt`` for ``k = 0 .. K-1`` (``K = max_steps + 1 + future_steps``, the extra steps
    for the oracle's look-ahead at the end), NaN where the human is absent (``as-recorded`` only:
    ``walk-in`` extends every track over the grid, :mod:`lrmpc.sim.humans.walk_in`);
    ``present`` ``(K, N)``; ``ids`` ``(N,)`` the pedestrians' ids in the file.
    """

    def __init__(self, scenario, episode: ReplayEpisode, rec: Recording, future_steps: int = 40):
        from lrmpc.sim.humans.social_force import social_force_accelerations

        self._sf = social_force_accelerations
        cfg = scenario.crowd.replay
        self.scenario, self.episode, self.dt = scenario, episode, scenario.dt
        self.reactive = bool(scenario.crowd.reactive)
        offset = np.asarray(cfg.offset if cfg.offset is not None else (-rec.center[0], -rec.center[1]), float)
        k_total = scenario.max_steps + 1 + int(future_steps)
        self.ids, self.positions, self.velocities = episode_tracks(
            rec, scenario, episode.start_time, scenario.max_steps, k_total, cfg.entry, offset
        )
        self.present = ~np.isnan(self.positions[..., 0])
        self.omega = 2.0 / cfg.return_time

    @property
    def n(self) -> int:
        return self.positions.shape[1]

    def state(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Recorded positions and velocities ``(N, 2)`` at grid step ``k`` (copies; NaN: absent)."""
        k = min(k, len(self.positions) - 1)
        return self.positions[k].copy(), self.velocities[k].copy()

    def future(self, k: int, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """Recorded positions ``(N, steps + 1, 2)`` at grid steps ``k .. k + steps`` (the last
        recorded grid step repeated past the end of the grid) and ``present`` ``(N, steps + 1)``."""
        idx = np.minimum(np.arange(k, k + steps + 1), len(self.positions) - 1)
        return self.positions[idx].transpose(1, 0, 2).copy(), self.present[idx].T.copy()

    def step(self, k: int, pos, vel, robot_position, robot_radius: float, sf_config):
        """The humans' positions and velocities ``(N, 2)`` at step ``k + 1`` from their state
        ``pos`` / ``vel`` at step ``k`` (the recording; reactive: plus the deviation model)."""
        new_pos, new_vel = self.state(k + 1)
        if not self.reactive:
            return new_pos, new_vel
        rec_pos, rec_vel = self.state(k)
        both = np.flatnonzero(self.present[min(k, len(self.present) - 1)] & ~np.isnan(new_pos[:, 0]))
        if len(both) == 0:
            return new_pos, new_vel
        p, v = pos[both], vel[both]
        e, u = p - rec_pos[both], v - rec_vel[both]
        radii = np.full(len(both), self.scenario.crowd.radius)
        # social-force agent repulsion of the robot: the goal term is (0 - v) / tau with goal = position
        # and v_pref = 0, so adding v / tau back leaves the repulsion alone
        acc = self._sf(
            p,
            v,
            radii,
            p,
            np.zeros(len(both)),
            sf_config,
            others_pos=np.asarray(robot_position, float)[None],
            others_radii=np.array([robot_radius]),
            mutual=False,
        )
        a_rep = acc + v / sf_config.tau
        w, dt = self.omega, self.dt
        u = u + dt * (a_rep - 2 * w * u - w * w * e)
        e = e + dt * u
        new_pos[both] = new_pos[both] + e
        new_vel[both] = new_vel[both] + u
        return new_pos, new_vel
