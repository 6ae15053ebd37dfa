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
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import EllipseCollection, LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Rectangle

from lrmpc.eval.episode import EpisodeTrace, explanation_points
from lrmpc.io import atomic_path

ROBOT_COLOR = "#f2c14e"  # yellow, as in the paper's Fig. 9
GOAL_COLOR = "#d62728"
VISIBLE_COLOR = "#2ca02c"  # humans inside the sensing range (green in Fig. 9)
HIDDEN_COLOR = "#d62728"  # humans outside it (red in Fig. 9)
OBSTACLE_COLOR = "#9e9e9e"
CANDIDATE_COLOR = "#ff7f0e"
REJECTED_COLOR = "#8c8c8c"
CHOSEN_COLOR = "#00a651"
GLOBAL_PATH_COLOR = "#1f77b4"
PREDICTED_COLOR = "#00a651"

# explanation entries the animation draws (others, such as ORCA's "preferred_velocity", are ignored)
EXPLANATION_KEYS = ("candidates", "rejected", "chosen", "global_path", "predicted_trajectory")


def _new_figure(figsize: tuple[float, float], dpi: float, layout: str | None = None) -> Figure:
    fig = Figure(figsize=figsize, dpi=dpi, layout=layout)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | os.PathLike, **kwargs) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", **kwargs)
    return path


def _draw_world(ax, trace: EpisodeTrace, *, goal_size: float = 14.0) -> None:
    """Arena bounds, static obstacles and the goal; equal aspect, limits at the arena."""
    w, h = trace.scenario.arena_size
    ax.add_patch(Rectangle((-w / 2, -h / 2), w, h, fill=False, lw=0.8, ec="0.3"))
    for c, r in zip(trace.obstacle_centers, trace.obstacle_radii):
        ax.add_patch(Circle(tuple(c), float(r), fc=OBSTACLE_COLOR, ec="0.35", lw=0.6, zorder=2))
    ax.plot(*trace.robot_goal, marker="*", ms=goal_size, color=GOAL_COLOR, mec="k", mew=0.4, ls="none", zorder=6)
    margin = 0.5
    ax.set_xlim(-w / 2 - margin, w / 2 + margin)
    ax.set_ylim(-h / 2 - margin, h / 2 + margin)
    ax.set_aspect("equal")


def _bare(ax) -> None:
    """No ticks and no axes frame (the arena rectangle is the frame)."""
    ax.set_xticks([])
    ax.set_yticks([])
    for spine in ax.spines.values():
        spine.set_visible(False)


def _outcome_text(trace: EpisodeTrace) -> str:
    text = f"{trace.outcome} after {trace.time_s:.1f} s"
    if trace.outcome == "collision" and trace.collision_kind:
        text = f"{trace.outcome} ({trace.collision_kind}) after {trace.time_s:.1f} s"
    return text


def path_length(trace: EpisodeTrace) -> float:
    """Length (m) of the robot's path."""
    return float(np.linalg.norm(np.diff(trace.robot_positions, axis=0), axis=1).sum())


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
    t = np.arange(len(trace.robot_positions)) * trace.dt
    # human paths, faint, and their final positions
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
    # robot path coloured by time; the colour bar spans the map's height (an inset follows the aspect)
    pts = trace.robot_positions
    if len(pts) > 1:
        segs = np.stack([pts[:-1], pts[1:]], axis=1)
        lc = LineCollection(segs, cmap="viridis", lw=2.2, zorder=4)
        lc.set_array(t[1:])
        ax.add_collection(lc)
        cbar = fig.colorbar(lc, cax=ax.inset_axes((1.0 + 0.12 / aw, 0.0, 0.18 / aw, 1.0)))
        cbar.set_label("time [s]")
    ax.plot(*pts[0], marker="s", ms=8, color="k", ls="none", zorder=6, label="start")
    ax.add_patch(Circle(tuple(pts[-1]), trace.robot_radius, fc=ROBOT_COLOR, ec="k", lw=0.8, zorder=5))
    if trace.outcome == "collision":
        ax.plot(*pts[-1], marker="x", ms=12, mew=2.0, color=GOAL_COLOR, ls="none", zorder=7)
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
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(
        f"{trace.method} in {trace.scenario.name} (seed {trace.seed}, ep {trace.episode})\n"
        f"{_outcome_text(trace)}, path {path_length(trace):.1f} m",
        fontsize=10,
    )
    return fig


def _discs(centers, radii, ax, colors, **kwargs) -> EllipseCollection:
    """Circles with radii in data units (one collection: cheap to move every frame)."""
    d = 2.0 * np.broadcast_to(np.asarray(radii, float), (len(centers),))
    return EllipseCollection(
        d,
        d,
        np.zeros(len(d)),
        units="xy",
        offsets=np.asarray(centers, float).reshape(-1, 2),
        offset_transform=ax.transData,
        facecolors=colors,
        edgecolors="k",
        linewidths=0.4,
        **kwargs,
    )


def frame_indices(n_states: int, max_frames: int) -> np.ndarray:
    """At most ``max_frames`` state indices spread evenly over ``0 .. n_states - 1``, both ends included."""
    if n_states <= 0:
        return np.zeros(0, dtype=int)
    n = int(max(2, min(n_states, max_frames)))
    return np.unique(np.linspace(0, n_states - 1, n).round().astype(int))


def _split_candidates(expl: Mapping) -> tuple[np.ndarray, np.ndarray]:
    """(kept, rejected) candidate waypoints of one explanation."""
    cand = explanation_points(expl, "candidates")
    rejected = expl.get("rejected")
    if rejected is None or len(cand) == 0:
        return cand, np.empty((0, 2))
    mask = np.asarray(rejected, dtype=bool).reshape(-1)
    if mask.shape[0] != cand.shape[0]:
        return cand, np.empty((0, 2))
    return cand[~mask], cand[mask]


VIDEO_FORMATS = ("gif", "mp4")
LONG_SIDE_PX = 800  # default long side (pixels) of an animation frame


def arena_extent(trace: EpisodeTrace, margin: float = 0.5) -> tuple[float, float]:
    """Width and height (m) of what a drawing shows: the arena plus ``margin`` on every side."""
    w, h = trace.scenario.arena_size
    return w + 2 * margin, h + 2 * margin


def _fit(extent: tuple[float, float], long_side: float) -> tuple[float, float]:
    """``(width, height)`` with the aspect ratio of ``extent`` and the longer one equal to ``long_side``."""
    w, h = extent
    return (long_side, long_side * h / w) if w >= h else (long_side * w / h, long_side)


def animation_layout(trace: EpisodeTrace, long_side_px: int = LONG_SIDE_PX, dpi: float = 100.0):
    """Pixel size ``(width, height)`` of the animation's frames and the axes rectangle (figure fractions).

    The arena's axes get ``long_side_px`` on their longer side and keep its aspect ratio; a header
    strip above them holds the title, the clock and the outcome, a strip below the legend, so
    nothing is drawn over the arena. Both sizes are even (H.264 needs it)."""
    aw, ah = _fit(arena_extent(trace), long_side_px)
    ah = max(ah, 2.5 * dpi)  # very wide arenas: at least 2.5 in of map (aspect kept by set_aspect)
    aw = max(aw, 2.5 * dpi)
    width = max(aw, 6.0 * dpi)  # room for the title and the legend
    ncol = 6 if width >= 7.5 * dpi else 3
    top, bottom = 0.75 * dpi, (0.45 if ncol == 6 else 0.75) * dpi
    height = ah + top + bottom
    width_px, height_px = 2 * round(width / 2), 2 * round(height / 2)
    rect = ((width_px - aw) / 2 / width_px, bottom / height_px, aw / width_px, ah / height_px)
    return (width_px, height_px), rect, ncol


def _legend_handles(has_expl: bool) -> list[Line2D]:
    handles = [
        Line2D([], [], marker="o", ms=8, color=ROBOT_COLOR, mec="k", ls="none", label="robot"),
        Line2D([], [], marker="*", ms=10, color=GOAL_COLOR, mec="k", mew=0.4, ls="none", label="goal"),
        Line2D([], [], color="0.3", ls="--", label="sensing range"),
        Line2D([], [], marker="o", ms=7, color=VISIBLE_COLOR, mec="k", ls="none", label="human, sensed"),
        Line2D([], [], marker="o", ms=7, color=HIDDEN_COLOR, mec="k", ls="none", label="human, not sensed"),
        Line2D([], [], marker="o", ms=8, color=OBSTACLE_COLOR, ls="none", label="obstacle"),
    ]
    if has_expl:
        handles += [
            Line2D([], [], marker="o", ms=5, color=CANDIDATE_COLOR, ls="none", label="candidates"),
            Line2D([], [], marker="x", ms=6, color=REJECTED_COLOR, ls="none", label="rejected"),
            Line2D([], [], marker="D", ms=6, color=CHOSEN_COLOR, mec="k", ls="none", label="chosen"),
            Line2D([], [], color=GLOBAL_PATH_COLOR, lw=1.6, label="global path"),
            Line2D([], [], color=PREDICTED_COLOR, lw=1.6, ls="--", label="MPC plan"),
        ]
    return handles


def animate_episode(
    trace: EpisodeTrace,
    path: str | os.PathLike,
    *,
    fps: float = 10.0,
    max_frames: int = 200,
    trail_s: float = 3.0,
    long_side_px: int = LONG_SIDE_PX,
    figsize: tuple[float, float] | None = None,
    dpi: float = 100.0,
) -> Path:
    """Write an animation of the episode to ``path`` (GIF or MP4, from the suffix) and return the path.

    Frames keep the arena's aspect ratio with ``long_side_px`` pixels on the map's longer side
    (:func:`animation_layout`; ``figsize`` in inches, if given, sets that long side to
    ``max(figsize) * dpi`` instead), with the title, clock, outcome and legend outside the map.
    At most ``max_frames`` frames, spread evenly over the episode (the last state always shown and
    held for about a second). Each frame: robot disc with its sensing circle, goal, static
    obstacles, humans coloured by whether the robot senses them (``trace.visible``), trails of the
    last ``trail_s`` seconds, and (when the trace holds explanations) the planner's candidates,
    rejected candidates, chosen waypoint, global path and MPC predicted trajectory.

    MP4 is H.264 through imageio's ffmpeg plugin (``pip install 'lrmpc[video]'``; its wheel ships
    ffmpeg); a missing plugin raises ``ImportError`` naming it before anything is drawn.
    """
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in VIDEO_FORMATS:
        raise ValueError(
            f"animation format must be one of {', '.join(VIDEO_FORMATS)} (from the suffix), got {path.name}"
        )
    if fmt == "mp4":
        require_ffmpeg()
    if figsize is not None:
        long_side_px = int(round(max(figsize) * dpi))
    (width_px, height_px), rect, ncol = animation_layout(trace, long_side_px, dpi)
    fig = _new_figure((width_px / dpi, height_px / dpi), dpi)
    scale = min(1.0, max(0.6, long_side_px / LONG_SIDE_PX))  # fonts follow the frame size, never tiny
    ax = fig.add_axes(rect)
    _bare(ax)
    _draw_world(ax, trace, goal_size=16.0 * scale)
    rp, hp, vis = trace.robot_positions, trace.human_positions, trace.visible
    n_states = len(rp)
    frames = frame_indices(n_states, max_frames)
    trail = max(1, int(round(trail_s / trace.dt)))
    sensing = trace.scenario.robot.sensing_range
    explanations = trace.explanations or []
    has_expl = any(isinstance(e, Mapping) and any(k in e for k in EXPLANATION_KEYS) for e in explanations)

    robot_trail = ax.plot([], [], color=ROBOT_COLOR, lw=2.0, zorder=3)[0]
    human_trails = LineCollection([], colors="0.5", lw=0.9, alpha=0.6, zorder=2)
    ax.add_collection(human_trails)
    humans = _discs(hp[0], trace.human_radii, ax, HIDDEN_COLOR, zorder=4)
    ax.add_collection(humans)
    sensing_circle = Circle(tuple(rp[0]), sensing, fill=False, ls="--", lw=1.0, ec="0.3", zorder=3)
    robot = Circle(tuple(rp[0]), trace.robot_radius, fc=ROBOT_COLOR, ec="k", lw=0.8, zorder=6)
    ax.add_patch(sensing_circle)
    ax.add_patch(robot)
    global_path = ax.plot([], [], color=GLOBAL_PATH_COLOR, lw=1.6, zorder=3)[0]
    predicted = ax.plot([], [], color=PREDICTED_COLOR, lw=1.6, ls="--", zorder=5)[0]
    candidates = ax.scatter([], [], s=16 * scale, c=CANDIDATE_COLOR, zorder=5)
    rejected = ax.scatter([], [], s=22 * scale, c=REJECTED_COLOR, marker="x", linewidths=1.0, zorder=5)
    chosen = ax.scatter([], [], s=70 * scale, c=CHOSEN_COLOR, marker="D", edgecolors="k", linewidths=0.6, zorder=7)
    title_y, clock_y = 1.0 - 0.22 * dpi / height_px, 1.0 - 0.55 * dpi / height_px  # in the header strip
    fig.text(
        0.5, title_y, f"{trace.method} in {trace.scenario.name} (seed {trace.seed}, ep {trace.episode})",
        ha="center", va="center", fontsize=13 * scale, weight="bold",
    )  # fmt: skip
    clock = fig.text(0.03, clock_y, "", ha="left", va="center", fontsize=12 * scale, family="monospace")
    status = fig.text(0.97, clock_y, "", ha="right", va="center", fontsize=12 * scale)
    fig.legend(
        handles=_legend_handles(has_expl),
        loc="lower center",
        ncol=ncol if not has_expl else max(ncol, 6) if ncol == 6 else 4,
        fontsize=9.5 * scale,
        frameon=False,
        handlelength=1.4,
        columnspacing=1.0,
        borderaxespad=0.2,
    )

    def update(i: int) -> None:
        lo = max(0, i - trail)
        robot.center = tuple(rp[i])
        sensing_circle.center = tuple(rp[i])
        robot_trail.set_data(rp[: i + 1, 0], rp[: i + 1, 1])
        if trace.n_humans:
            humans.set_offsets(hp[i])
            humans.set_facecolor(np.where(vis[i], VISIBLE_COLOR, HIDDEN_COLOR))
            human_trails.set_segments(list(hp[lo : i + 1].transpose(1, 0, 2)))
        expl = explanations[i] if i < len(explanations) and isinstance(explanations[i], Mapping) else {}
        kept, rej = _split_candidates(expl)
        candidates.set_offsets(kept)
        rejected.set_offsets(rej)
        chosen.set_offsets(explanation_points(expl, "chosen"))
        gp = explanation_points(expl, "global_path")
        global_path.set_data(gp[:, 0], gp[:, 1])
        pt = explanation_points(expl, "predicted_trajectory")
        if len(pt):
            pt = np.vstack([rp[i], pt])
        predicted.set_data(pt[:, 0], pt[:, 1])
        clock.set_text(f"t = {i * trace.dt:5.1f} s")
        status.set_text(_outcome_text(trace) if i == n_states - 1 else "")

    hold = int(round(fps))  # hold the last frame for about a second so the outcome can be read
    sequence = [int(i) for i in frames] + [int(frames[-1])] * hold if len(frames) else []

    # blitting: the static part (arena, obstacles, goal, title, legend) is drawn once; each frame
    # restores it and draws only the moving artists, in z order
    moving = [robot_trail, human_trails, humans, sensing_circle, robot, global_path, predicted]
    moving += [candidates, rejected, chosen]
    moving.sort(key=lambda a: a.get_zorder())
    for artist in [*moving, clock, status]:
        artist.set_animated(True)
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)

    def rendered():
        for i in sequence:
            update(i)
            fig.canvas.restore_region(background)
            for artist in moving:
                ax.draw_artist(artist)
            fig.draw_artist(clock)
            fig.draw_artist(status)
            yield np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()

    with atomic_path(path) as tmp:
        (_write_mp4 if fmt == "mp4" else _write_gif)(tmp, rendered(), fps)
    return path


def _write_gif(path: Path, frames, fps: float) -> None:
    from PIL import Image

    frames = list(frames)
    # one palette for the whole animation, from the first, middle and last frames (no flicker)
    sample = np.concatenate([frames[0], frames[len(frames) // 2], frames[-1]], axis=0)
    palette = Image.fromarray(sample).quantize(colors=255, method=Image.Quantize.MEDIANCUT)
    images = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0)


def require_ffmpeg() -> None:
    """Raise ``ImportError`` naming the extra when imageio's ffmpeg plugin is not installed."""
    import importlib.util

    if importlib.util.find_spec("imageio_ffmpeg") is None or importlib.util.find_spec("imageio") is None:
        raise ImportError("MP4 output needs imageio and imageio-ffmpeg: pip install 'lrmpc[video]'")


def _write_mp4(path: Path, frames, fps: float) -> None:
    import imageio.v2 as imageio

    with imageio.get_writer(
        path, format="FFMPEG", fps=fps, codec="libx264", quality=8, macro_block_size=2, ffmpeg_log_level="error"
    ) as writer:
        for frame in frames:
            writer.append_data(frame)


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
                ax.text(
                    0.5,
                    0.02,
                    f"episode ended at {last * tr.dt:.1f} s",
                    transform=ax.transAxes,
                    ha="center",
                    va="bottom",
                    fontsize=6,
                    color=GOAL_COLOR,
                    zorder=8,
                )
            if c == 0:
                ax.set_ylabel(f"({chr(ord('a') + r)}) {name}\n{_outcome_text(tr)}", fontsize=7)
    first = next(iter(traces.values()))
    handles = [
        Line2D([], [], marker="o", ms=7, color=ROBOT_COLOR, mec="k", ls="none", label="robot"),
        Line2D([], [], marker="*", ms=9, color=GOAL_COLOR, mec="k", mew=0.4, ls="none", label="goal"),
        Line2D([], [], color="0.3", ls="--", label="sensor range"),
        Line2D([], [], marker="o", ms=7, color=OBSTACLE_COLOR, ls="none", label="static obstacle"),
        Line2D([], [], marker="o", ms=5, color=VISIBLE_COLOR, mec="k", ls="none", label="human, sensed"),
        Line2D([], [], marker="o", ms=5, color=HIDDEN_COLOR, mec="k", ls="none", label="human, not sensed"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=6.5, frameon=False)
    fig.suptitle(f"{first.scenario.name}, seed {first.seed}, episode {first.episode}", fontsize=9)
    return _save(fig, path)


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
