"""Pictures and animations of episodes: a trajectory plot, an animated GIF and the paper's Fig. 9.

Drawing uses matplotlib's object-oriented API on an Agg canvas (no ``pyplot``, no global backend
switch), so importing this module never changes the backend of an interactive session. Import it
lazily: ``lrmpc`` and the simulator do not need matplotlib.

Explanations are drawn the way the paper's Figs. 2 and 10 do: candidate waypoints as orange dots,
candidates the filters rejected as grey crosses, the chosen waypoint green, the global path as a
blue line and the MPC's predicted trajectory as a green dashed line.

Every file is written atomically (to a temporary file in the same directory, then ``os.replace``),
so a reader never sees a half-written picture.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

from lrmpc.eval.animation import (  # noqa: F401  (re-exported)
    LONG_SIDE_PX,
    VIDEO_FORMATS,
    animate_episode,
    animation_layout,
    frame_indices,
    require_ffmpeg,
)
from lrmpc.eval.drawing import (  # noqa: F401  (re-exported)
    CANDIDATE_COLOR,
    CHOSEN_COLOR,
    EXPLANATION_KEYS,
    GLOBAL_PATH_COLOR,
    GOAL_COLOR,
    HIDDEN_COLOR,
    OBSTACLE_COLOR,
    PREDICTED_COLOR,
    REJECTED_COLOR,
    ROBOT_COLOR,
    VISIBLE_COLOR,
    _bare,
    _discs,
    _draw_world,
    _fit,
    _new_figure,
    _outcome_text,
    _save,
    arena_extent,
    path_length,
)
from lrmpc.eval.episode import EpisodeTrace


def draw_trajectory(
    trace: EpisodeTrace, path: str | os.PathLike, *, long_side_in: float = 7.0, dpi: float = 120
) -> Path:
    """Draw the whole episode on one picture (:func:`trajectory_figure`) and save it to ``path``
    (format from the suffix), cropped to what is drawn."""
    return _save(
        trajectory_figure(trace, long_side_in=long_side_in, dpi=dpi), path, bbox_inches="tight", pad_inches=0.15
    )


def trajectory_figure(trace: EpisodeTrace, *, long_side_in: float = 7.0, dpi: float = 120) -> Figure:
    """The whole episode on one figure.

    Arena, static obstacles, the robot's path coloured by time, start and goal, every human's path
    (faint) and final position, and the outcome in the title. The map keeps the arena's aspect ratio
    with ``long_side_in`` inches on its longer side; the colour bar is as tall as the map, the legend
    sits below it, so nothing covers the arena.
    """
    aw, ah = _fit(arena_extent(trace), long_side_in)
    fig = _new_figure((aw + 1.6, ah + 1.2), dpi)
    ax = fig.add_axes((0.8 / (aw + 1.6), 0.6 / (ah + 1.2), aw / (aw + 1.6), ah / (ah + 1.2)))
    _draw_world(ax, trace)
    _draw_human_paths(ax, trace)
    _draw_robot_path(fig, ax, trace, aw)
    _trajectory_legend(ax, aw, ah)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(
        f"{trace.method} in {trace.scenario.name} (seed {trace.seed}, ep {trace.episode})\n"
        f"{_outcome_text(trace)}, path {path_length(trace):.1f} m",
        fontsize=10,
    )
    return fig


def _draw_human_paths(ax, trace: EpisodeTrace) -> None:
    """Every human's path, faint, and its final position (coloured by whether it was sensed then)."""
    for j in range(trace.n_humans):
        ax.plot(
            trace.human_positions[:, j, 0], trace.human_positions[:, j, 1], lw=0.6, color="0.55", alpha=0.35, zorder=1
        )
    final_h = trace.human_positions[-1]
    final_vis = trace.visible[-1]
    if trace.n_humans:
        ax.add_collection(
            _discs(
                final_h, trace.human_radii, ax, np.where(final_vis, VISIBLE_COLOR, HIDDEN_COLOR), alpha=0.7, zorder=3
            )
        )


def _draw_robot_path(fig: Figure, ax, trace: EpisodeTrace, aw: float) -> None:
    """The robot's path coloured by time with a colour bar as tall as the map (``aw`` in wide), its
    start, its final position and a cross on a collision."""
    t = np.arange(len(trace.robot_positions)) * trace.dt
    pts = trace.robot_positions
    if len(pts) > 1:
        segs = np.stack([pts[:-1], pts[1:]], axis=1)
        lc = LineCollection(segs, cmap="viridis", lw=2.2, zorder=4)
        lc.set_array(t[1:])
        ax.add_collection(lc)
        # the colour bar spans the map's height (an inset follows the aspect)
        cbar = fig.colorbar(lc, cax=ax.inset_axes((1.0 + 0.12 / aw, 0.0, 0.18 / aw, 1.0)))
        cbar.set_label("time [s]")
    ax.plot(*pts[0], marker="s", ms=8, color="k", ls="none", zorder=6, label="start")
    ax.add_patch(Circle(tuple(pts[-1]), trace.robot_radius, fc=ROBOT_COLOR, ec="k", lw=0.8, zorder=5))
    if trace.outcome == "collision":
        ax.plot(*pts[-1], marker="x", ms=12, mew=2.0, color=GOAL_COLOR, ls="none", zorder=7)


def _trajectory_legend(ax, aw: float, ah: float) -> None:
    """The trajectory figure's legend, below the map of ``aw`` x ``ah`` inches."""
    handles = [
        Line2D([], [], marker="s", color="k", ls="none", label="start"),
        Line2D([], [], marker="*", ms=10, color=GOAL_COLOR, mec="k", mew=0.4, ls="none", label="goal"),
        Line2D([], [], marker="o", ms=8, color=ROBOT_COLOR, mec="k", ls="none", label="robot (final)"),
        Line2D([], [], color="0.55", alpha=0.6, label="human paths"),
        Line2D([], [], marker="o", color=VISIBLE_COLOR, ls="none", label="human at end, sensed"),
        Line2D([], [], marker="o", color=HIDDEN_COLOR, ls="none", label="human at end, not sensed"),
    ]
    ax.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.5 / ah),  # below the x label
        ncol=3 if aw >= 4.5 else 2,
        fontsize=8,
        frameon=False,
    )


def _snapshot(ax, trace: EpisodeTrace, i: int, *, trail_s: float = 3.0, numbers: bool = True) -> None:
    """One Fig. 9 panel: the state at index ``i`` with the robot's path so far."""
    _draw_world(ax, trace, goal_size=10.0)
    rp, hp = trace.robot_positions, trace.human_positions
    ax.plot(rp[: i + 1, 0], rp[: i + 1, 1], color="#b8860b", lw=1.2, zorder=3)
    ax.add_patch(
        Circle(tuple(rp[i]), trace.scenario.robot.sensing_range, fill=False, ls="--", lw=0.7, ec="0.3", zorder=3)
    )
    ax.add_patch(Circle(tuple(rp[i]), trace.robot_radius, fc=ROBOT_COLOR, ec="k", lw=0.7, zorder=6))
    if trace.n_humans:
        lo = max(0, i - max(1, int(round(trail_s / trace.dt))))
        ax.add_collection(
            LineCollection(list(hp[lo : i + 1].transpose(1, 0, 2)), colors="0.5", lw=0.6, alpha=0.6, zorder=2)
        )
        ax.add_collection(
            _discs(hp[i], trace.human_radii, ax, np.where(trace.visible[i], VISIBLE_COLOR, HIDDEN_COLOR), zorder=4)
        )
        if numbers:
            for j, p in enumerate(hp[i]):
                ax.text(p[0], p[1] + 0.45, str(j + 1), fontsize=4.5, ha="center", va="bottom", color="0.15", zorder=5)
    if i == len(rp) - 1 and trace.outcome == "collision":
        ax.plot(*rp[i], marker="x", ms=9, mew=1.8, color=GOAL_COLOR, ls="none", zorder=7)
    _bare(ax)


def default_times(traces: Mapping[str, EpisodeTrace], n: int = 3) -> list[float]:
    """``n`` time points spread evenly over the shortest episode, the last at its end (on the ``dt`` grid)."""
    shortest = min(traces.values(), key=lambda tr: tr.time_s)
    steps = np.linspace(0, shortest.n_steps, n + 1)[1:].round()
    return [float(k * shortest.dt) for k in steps]


def compare_figure(
    traces: Mapping[str, EpisodeTrace],
    path: str | os.PathLike,
    times: Sequence[float] | None = None,
    *,
    panel_in: float = 2.3,
    dpi: float = 150,
) -> Path:
    """The paper's Fig. 9: several methods on the same episode at a few time points.

    One row per method (in the order of ``traces``), one column per time point (T1, T2, ...); each
    panel keeps the arena's aspect ratio with ``panel_in`` inches on its longer side.
    ``times`` (s) default to :func:`default_times` (three points over the shortest episode). A
    method whose episode ended before a time point shows its final state, labelled "ended".
    Raises ``ValueError`` when ``traces`` is empty or the traces are not of the same episode.
    """
    times = _compare_times(traces, times)
    rows, cols = len(traces), len(times)
    pw, ph = _fit(arena_extent(next(iter(traces.values()))), panel_in)  # the arena's aspect, long side panel_in
    fig = _new_figure((pw * cols + 0.6, ph * rows + 0.9), dpi, layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    for r, (name, tr) in enumerate(traces.items()):
        last = len(tr.robot_positions) - 1
        for c, t in enumerate(times):
            ax = axes[r][c]
            i = min(int(round(t / tr.dt)), last)
            _snapshot(ax, tr, i)
            if r == 0:
                ax.set_title(f"T{c + 1} = {t:.1f} s", fontsize=8, pad=3)
            if t > last * tr.dt + 1e-9:
                _ended_note(ax, last * tr.dt)
            if c == 0:
                ax.set_ylabel(f"({chr(ord('a') + r)}) {name}\n{_outcome_text(tr)}", fontsize=7)
    first = next(iter(traces.values()))
    _compare_legend(fig)
    fig.suptitle(f"{first.scenario.name}, seed {first.seed}, episode {first.episode}", fontsize=9)
    return _save(fig, path)


def _compare_times(traces: Mapping[str, EpisodeTrace], times) -> list[float]:
    """The time points (s) of :func:`compare_figure` (None: :func:`default_times`), checked with the
    traces (at least one, all of the same episode); raises ``ValueError`` naming what is wrong."""
    if not traces:
        raise ValueError("compare_figure needs at least one trace")
    keys = {(tr.scenario.name, tr.seed, tr.episode) for tr in traces.values()}
    if len(keys) > 1:
        raise ValueError(f"traces are not of the same episode (scenario, seed, episode): {sorted(keys)}")
    times = default_times(traces) if times is None else [float(t) for t in times]
    if not times:
        raise ValueError("compare_figure needs at least one time point")
    if any(not np.isfinite(t) or t < 0 for t in times):
        raise ValueError(f"time points must be finite and >= 0, got {times}")
    return times


def _ended_note(ax, end_s: float) -> None:
    """The note at the bottom of a panel whose episode ended (at ``end_s`` s) before its time point."""
    ax.text(
        0.5,
        0.02,
        f"episode ended at {end_s:.1f} s",
        transform=ax.transAxes,
        ha="center",
        va="bottom",
        fontsize=6,
        color=GOAL_COLOR,
        zorder=8,
    )


def _compare_legend(fig: Figure) -> None:
    """The legend of :func:`compare_figure`, below the panels."""
    handles = [
        Line2D([], [], marker="o", ms=7, color=ROBOT_COLOR, mec="k", ls="none", label="robot"),
        Line2D([], [], marker="*", ms=9, color=GOAL_COLOR, mec="k", mew=0.4, ls="none", label="goal"),
        Line2D([], [], color="0.3", ls="--", label="sensor range"),
        Line2D([], [], marker="o", ms=7, color=OBSTACLE_COLOR, ls="none", label="static obstacle"),
        Line2D([], [], marker="o", ms=5, color=VISIBLE_COLOR, mec="k", ls="none", label="human, sensed"),
        Line2D([], [], marker="o", ms=5, color=HIDDEN_COLOR, mec="k", ls="none", label="human, not sensed"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=6.5, frameon=False)


def paths_over_crowd(
    traces: Mapping[str, EpisodeTrace], path: str | os.PathLike, *, figsize=(7.0, 7.0), dpi: float = 130
) -> Path:
    """The robot's path of each method over the crowd of one episode (e.g. a replayed recording).

    The crowd is drawn from the longest trace: every human's path during it as a faint line (absent
    stretches, NaN, are gaps) with a dot where it is first seen; each method's robot path in its
    own colour, ending in a circle (success), a cross (collision) or a square (timeout). Raises
    ``ValueError`` when ``traces`` is empty or not of the same episode.
    """
    if not traces:
        raise ValueError("paths_over_crowd needs at least one trace")
    keys = {(tr.scenario.name, tr.seed, tr.episode) for tr in traces.values()}
    if len(keys) > 1:
        raise ValueError(f"traces are not of the same episode (scenario, seed, episode): {sorted(keys)}")
    longest = max(traces.values(), key=lambda tr: tr.n_steps)
    fig = _new_figure(figsize, dpi)
    ax = fig.add_subplot()
    _draw_world(ax, longest)
    hp = longest.human_positions
    for j in range(longest.n_humans):
        ax.plot(hp[:, j, 0], hp[:, j, 1], lw=0.7, color="0.6", alpha=0.6, zorder=1)
        seen = np.flatnonzero(~np.isnan(hp[:, j, 0]))
        if len(seen):
            ax.plot(*hp[seen[0], j], marker="o", ms=2.5, color="0.45", ls="none", zorder=1)
    cmap = ["#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#7f7f7f"]
    ends = {"success": "o", "collision": "X", "timeout": "s"}
    handles = [Line2D([], [], color="0.6", label="humans (dot: first seen)")]
    for k, (name, tr) in enumerate(traces.items()):
        color = cmap[k % len(cmap)]
        rp = tr.robot_positions
        ax.plot(rp[:, 0], rp[:, 1], lw=1.8, color=color, zorder=4)
        ax.plot(*rp[-1], marker=ends.get(tr.outcome, "o"), ms=8, color=color, mec="k", mew=0.6, ls="none", zorder=5)
        handles.append(Line2D([], [], color=color, lw=1.8, label=f"{name}: {_outcome_text(tr)}"))
    ax.plot(*longest.robot_positions[0], marker="s", ms=8, color="k", ls="none", zorder=6)
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=2, fontsize=7, frameon=False)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    seen = int((~np.isnan(hp[..., 0])).any(axis=0).sum())
    ax.set_title(
        f"{longest.scenario.name} (seed {longest.seed}, episode {longest.episode}): "
        f"{seen} humans in these {longest.time_s:.0f} s; square start, star goal",
        fontsize=8,
    )
    fig.tight_layout()
    return _save(fig, path)
