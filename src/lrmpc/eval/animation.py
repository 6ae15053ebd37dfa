"""An episode as an animation (GIF or MP4): robot, humans coloured by whether they are sensed,
trails, and the planner's explanations, drawn as :mod:`lrmpc.eval.render` describes. Import it
lazily: it needs matplotlib."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

from lrmpc.eval.drawing import (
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
    arena_extent,
)
from lrmpc.eval.episode import EpisodeTrace, explanation_points
from lrmpc.io import atomic_path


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
    frames = frame_indices(len(trace.robot_positions), max_frames)
    artists = _Frame(fig, ax, trace, trail_s, scale, dpi, height_px, ncol)
    hold = int(round(fps))  # hold the last frame for about a second so the outcome can be read
    sequence = [int(i) for i in frames] + [int(frames[-1])] * hold if len(frames) else []
    with atomic_path(path) as tmp:
        (_write_mp4 if fmt == "mp4" else _write_gif)(tmp, artists.rendered(sequence), fps)
    return path


class _Frame:
    """The moving artists of an animation over its static part (arena, obstacles, goal, title,
    legend), and the frames: :meth:`update` sets them to state ``i``; :meth:`rendered` blits."""

    def __init__(self, fig, ax, trace: EpisodeTrace, trail_s: float, scale: float, dpi: float, height_px, ncol):
        self.fig, self.ax, self.trace = fig, ax, trace
        rp, hp = trace.robot_positions, trace.human_positions
        self.trail = max(1, int(round(trail_s / trace.dt)))
        self.explanations = trace.explanations or []
        has_expl = any(isinstance(e, Mapping) and any(k in e for k in EXPLANATION_KEYS) for e in self.explanations)
        self.robot_trail = ax.plot([], [], color=ROBOT_COLOR, lw=2.0, zorder=3)[0]
        self.human_trails = LineCollection([], colors="0.5", lw=0.9, alpha=0.6, zorder=2)
        ax.add_collection(self.human_trails)
        self.humans = _discs(hp[0], trace.human_radii, ax, HIDDEN_COLOR, zorder=4)
        ax.add_collection(self.humans)
        sensing = trace.scenario.robot.sensing_range
        self.sensing_circle = Circle(tuple(rp[0]), sensing, fill=False, ls="--", lw=1.0, ec="0.3", zorder=3)
        self.robot = Circle(tuple(rp[0]), trace.robot_radius, fc=ROBOT_COLOR, ec="k", lw=0.8, zorder=6)
        ax.add_patch(self.sensing_circle)
        ax.add_patch(self.robot)
        self.global_path = ax.plot([], [], color=GLOBAL_PATH_COLOR, lw=1.6, zorder=3)[0]
        self.predicted = ax.plot([], [], color=PREDICTED_COLOR, lw=1.6, ls="--", zorder=5)[0]
        self.candidates = ax.scatter([], [], s=16 * scale, c=CANDIDATE_COLOR, zorder=5)
        self.rejected = ax.scatter([], [], s=22 * scale, c=REJECTED_COLOR, marker="x", linewidths=1.0, zorder=5)
        self.chosen = ax.scatter(
            [], [], s=70 * scale, c=CHOSEN_COLOR, marker="D", edgecolors="k", linewidths=0.6, zorder=7
        )
        self._texts(trace, scale, dpi, height_px, ncol, has_expl)

    def _texts(self, trace: EpisodeTrace, scale: float, dpi: float, height_px, ncol, has_expl: bool) -> None:
        fig = self.fig
        title_y, clock_y = 1.0 - 0.22 * dpi / height_px, 1.0 - 0.55 * dpi / height_px  # in the header strip
        fig.text(
            0.5, title_y, f"{trace.method} in {trace.scenario.name} (seed {trace.seed}, ep {trace.episode})",
            ha="center", va="center", fontsize=13 * scale, weight="bold",
        )  # fmt: skip
        self.clock = fig.text(0.03, clock_y, "", ha="left", va="center", fontsize=12 * scale, family="monospace")
        self.status = fig.text(0.97, clock_y, "", ha="right", va="center", fontsize=12 * scale)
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

    def update(self, i: int) -> None:
        trace, rp, hp = self.trace, self.trace.robot_positions, self.trace.human_positions
        lo = max(0, i - self.trail)
        self.robot.center = tuple(rp[i])
        self.sensing_circle.center = tuple(rp[i])
        self.robot_trail.set_data(rp[: i + 1, 0], rp[: i + 1, 1])
        if trace.n_humans:
            self.humans.set_offsets(hp[i])
            self.humans.set_facecolor(np.where(trace.visible[i], VISIBLE_COLOR, HIDDEN_COLOR))
            self.human_trails.set_segments(list(hp[lo : i + 1].transpose(1, 0, 2)))
        ex = self.explanations
        expl = ex[i] if i < len(ex) and isinstance(ex[i], Mapping) else {}
        kept, rej = _split_candidates(expl)
        self.candidates.set_offsets(kept)
        self.rejected.set_offsets(rej)
        self.chosen.set_offsets(explanation_points(expl, "chosen"))
        gp = explanation_points(expl, "global_path")
        self.global_path.set_data(gp[:, 0], gp[:, 1])
        pt = explanation_points(expl, "predicted_trajectory")
        if len(pt):
            pt = np.vstack([rp[i], pt])
        self.predicted.set_data(pt[:, 0], pt[:, 1])
        self.clock.set_text(f"t = {i * trace.dt:5.1f} s")
        self.status.set_text(_outcome_text(trace) if i == len(rp) - 1 else "")

    def rendered(self, sequence):
        """RGB frames ``(H, W, 3)`` of the states ``sequence``, blitted: the static part is drawn once;
        each frame restores it and draws only the moving artists, in z order."""
        fig, ax = self.fig, self.ax
        moving = [self.robot_trail, self.human_trails, self.humans, self.sensing_circle, self.robot]
        moving += [self.global_path, self.predicted, self.candidates, self.rejected, self.chosen]
        moving.sort(key=lambda a: a.get_zorder())
        for artist in [*moving, self.clock, self.status]:
            artist.set_animated(True)
        fig.canvas.draw()
        background = fig.canvas.copy_from_bbox(fig.bbox)
        for i in sequence:
            self.update(i)
            fig.canvas.restore_region(background)
            for artist in moving:
                ax.draw_artist(artist)
            fig.draw_artist(self.clock)
            fig.draw_artist(self.status)
            yield np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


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
