"""How a recorded pedestrian enters and leaves a replayed episode (``crowd.replay.entry``).

A recording holds a pedestrian from the first to the last frame the tracker had them, and many
tracks begin or end in the middle of the scene. ``as-recorded`` keeps that cut: the pedestrian is
absent (NaN) before and after, so it can appear next to the robot, inside its sensing range, with
no history. ``walk-in`` (the default) extends every track of the episode over the episode's whole
time grid, so nobody appears or vanishes during an episode: a walker is first sensed when it
crosses the robot's sensing circle, whatever the robot does (at most ``(v_human + v_robot) dt``
inside it), and walks on when its recording ends.

**The rule**, for each end of a track (first samples before it, last samples after it):

1. *End velocity* ``v_e`` (m/s), Theil-Sen: for each coordinate, the median over the pairs
   ``i < j`` of the end's :data:`END_SAMPLES` samples (the first / last ones; all of them when the
   track is shorter) of ``(p_j - p_i) / (t_j - t_i)``. A straight walk at constant speed gives its
   velocity exactly; one misplaced sample among five moves it less than a mean or a single
   difference would. A single sample gives zero.
2. *Standing*: ``||v_e|| <`` :data:`STANDING_SPEED` (0.2 m/s): the pedestrian stands at its first
   (last) recorded position from the episode's start (until its end), velocity zero.
3. *Walking*: straight on at ``v_e``: ``p(t) = p_0 + v_0 (t - t_0)`` before the first sample
   ``(t_0, p_0)``, ``p(t) = p_n + v_n (t - t_n)`` after the last ``(t_n, p_n)``; velocity ``v_e``.
   The extension may leave the arena (people come from, and go to, beyond the recorded area).
   Position is continuous where it meets the recording; velocity is not (the recording's own end
   tangent is a single difference).
4. *Static obstacles* (the scenario's circles, inflated by the human's radius): when the straight
   extension would cross one, it is marched from the recorded end outwards in :data:`SUBSTEPS`
   moves of ``v_e dt / SUBSTEPS`` per grid step. A move that would enter an inflated circle goes
   to its edge and on along it (an arc about the centre, turning the way the move points,
   counter-clockwise when it points straight at the centre) for the rest of its length; once the
   walking direction points away from the circle it goes straight again. So the pedestrian walks
   around the obstacle at its speed, along the edge, and on parallel to its line. The velocity is
   then the finite difference towards the recorded end. A circle that contains the recorded end
   itself is ignored for that track (the recording does not know the scenario's obstacles); of
   overlapping circles, each move meets the first one it enters.

The humans of an episode, and the episode's robot start, goal and start time, are the same under
both rules (:func:`lrmpc.sim.humans.replay.sample_episode` reads the recording as recorded), so the
two give paired episodes.
"""

from __future__ import annotations

import numpy as np

#: The values of ``crowd.replay.entry``.
ENTRY_RULES: tuple[str, ...] = ("walk-in", "as-recorded")
#: Samples at each end of a track from which its end velocity is estimated (2 s at 2.5 Hz).
END_SAMPLES = 5
#: An end velocity (m/s) below this stands instead of walking in or out.
STANDING_SPEED = 0.2
#: Moves per grid step of an extension marched around static obstacles.
SUBSTEPS = 8
#: The index pairs ``i < j`` of ``n`` samples, ``n = 2 .. END_SAMPLES``.
_PAIRS = {n: np.triu_indices(n, k=1) for n in range(2, END_SAMPLES + 1)}


def end_velocity(times: np.ndarray, points: np.ndarray, end: str) -> np.ndarray:
    """Theil-Sen velocity ``(2,)`` m/s of the ``"first"`` or ``"last"`` :data:`END_SAMPLES` samples
    of one track (``times`` ``(n,)`` s increasing, ``points`` ``(n, 2)`` m); zeros for one sample."""
    times, points = np.asarray(times, float), np.asarray(points, float)
    sl = slice(None, END_SAMPLES) if end == "first" else slice(-END_SAMPLES, None)
    t, p = times[sl], points[sl]
    if len(t) < 2:
        return np.zeros(2)
    i, j = _PAIRS[len(t)]
    slopes = np.sort((p[j] - p[i]) / (t[j] - t[i])[:, None], axis=0)
    m = len(slopes)
    return 0.5 * (slopes[(m - 1) // 2] + slopes[m // 2])  # the median


def _crosses(a: np.ndarray, b: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> bool:
    """Whether the segment ``a -> b`` comes closer than ``radii`` to any of ``centers`` ``(M, 2)``."""
    d = b - a
    length2 = float(d @ d)
    s = np.clip(((centers - a) @ d) / length2, 0.0, 1.0) if length2 > 0 else np.zeros(len(centers))
    closest = a + s[:, None] * d
    return bool(np.any(np.linalg.norm(closest - centers, axis=1) < radii))


def _slide(q: np.ndarray, h: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """``q + h``, or, when that straight move enters one of the circles, to its edge and on along
    it (an arc, turning the way ``h`` points, counter-clockwise when straight at the centre) for
    the rest of the length ``||h||``."""
    a = float(h @ h)
    best, hit = 2.0, -1
    for m, (c, r) in enumerate(zip(centers, radii)):
        rel = q - c
        b, cc = float(rel @ h), float(rel @ rel) - r * r
        disc = b * b - a * cc
        if a == 0.0 or disc <= 0.0:
            continue
        s = (-b - np.sqrt(disc)) / a  # where the straight move enters the circle (fraction of h)
        if -1e-9 <= s <= 1.0 and s < best:
            best, hit = max(s, 0.0), m
    if hit < 0:
        return q + h
    c, r = centers[hit], radii[hit]
    contact = q + best * h
    n = (contact - c) / r
    turn = 1.0 if n[0] * h[1] - n[1] * h[0] >= 0 else -1.0
    angle = turn * (1.0 - best) * np.sqrt(a) / r
    cos, sin = np.cos(angle), np.sin(angle)
    rel = contact - c
    return c + np.array([cos * rel[0] - sin * rel[1], sin * rel[0] + cos * rel[1]])


def _march(anchor: np.ndarray, steps: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Positions ``(J, 2)`` reached from ``anchor`` by the displacements ``steps`` ``(J, 2)``, each
    in :data:`SUBSTEPS` straight or sliding moves (rule 4 of the module docstring)."""
    out = np.empty_like(steps)
    q = np.asarray(anchor, float).copy()
    for k, d in enumerate(steps):
        h = d / SUBSTEPS
        for _ in range(SUBSTEPS):
            q = _slide(q, h, centers, radii)
        out[k] = q
    return out


def extend_track(
    times: np.ndarray,
    points: np.ndarray,
    end_velocities: np.ndarray,
    grid: np.ndarray,
    pos: np.ndarray,
    vel: np.ndarray,
    centers: np.ndarray,
    radii: np.ndarray,
) -> None:
    """Fill the grid steps before the first and after the last sample of one track (NaN in ``pos``
    / ``vel`` ``(K, 2)``, the track resampled on ``grid`` ``(K,)`` s) by the module's rule, in
    place. ``end_velocities`` ``(2, 2)`` m/s: :func:`end_velocity` at its first and last samples. ``centers`` ``(M, 2)`` / ``radii`` ``(M,)`` m: the static obstacles already inflated by
    the human's radius."""
    times, points = np.asarray(times, float), np.asarray(points, float)
    for end, v, anchor_t, anchor_p, mask in (
        ("first", end_velocities[0], times[0], points[0], grid < times[0] - 1e-9),
        ("last", end_velocities[1], times[-1], points[-1], grid > times[-1] + 1e-9),
    ):
        idx = np.flatnonzero(mask)
        if len(idx) == 0:
            continue
        if np.hypot(*v) < STANDING_SPEED:
            pos[idx], vel[idx] = anchor_p, 0.0
            continue
        order = idx[::-1] if end == "first" else idx  # outwards from the recorded end
        t = grid[order]
        straight = anchor_p + (t - anchor_t)[:, None] * v
        free = np.hypot(*(anchor_p - centers).T) >= radii if len(radii) else np.zeros(0, bool)
        if not free.any() or not _crosses(anchor_p, straight[-1], centers[free], radii[free]):
            pos[order], vel[order] = straight, v
            continue
        dt = np.diff(np.concatenate([[anchor_t], t]))
        marched = _march(anchor_p, dt[:, None] * v, centers[free], radii[free])
        inner = np.vstack([anchor_p, marched[:-1]])  # each point's neighbour towards the recorded end
        pos[order] = marched
        vel[order] = (marched - inner) / dt[:, None]
