"""What the episode pictures share (:mod:`lrmpc.eval.render`, :mod:`lrmpc.eval.animation`): the
colours of the paper's figures, the Agg figure and its atomic save, the arena with its obstacles and
goal, discs in data units, and the drawn extent. Import it lazily: it needs matplotlib."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import EllipseCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle

from lrmpc.eval.episode import EpisodeTrace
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


def arena_extent(trace: EpisodeTrace, margin: float = 0.5) -> tuple[float, float]:
    """Width and height (m) of what a drawing shows: the arena plus ``margin`` on every side."""
    w, h = trace.scenario.arena_size
    return w + 2 * margin, h + 2 * margin


def _fit(extent: tuple[float, float], long_side: float) -> tuple[float, float]:
    """``(width, height)`` with the aspect ratio of ``extent`` and the longer one equal to ``long_side``."""
    w, h = extent
    return (long_side, long_side * h / w) if w >= h else (long_side * w / h, long_side)
