"""Rendering: pictures and GIFs are produced from traces (synthetic ones, no simulator needed)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from PIL import Image

from lrmpc.eval import render
from lrmpc.eval.episode import EpisodeTrace
from lrmpc.sim.scenario import builtin_scenario


def synthetic_trace(
    n_steps: int = 12, n_humans: int = 3, *, explain: bool = True, outcome: str = "timeout", episode: int = 0
) -> EpisodeTrace:
    """A hand-built trace: the robot walks diagonally, humans walk across, explanations vary per step."""
    scenario = builtin_scenario("obstacle-unaware")
    dt = scenario.dt
    t = np.arange(n_steps + 1) * dt
    robot = np.stack([-8 + 0.8 * t, -8 + 0.8 * t], axis=1)
    j = np.arange(n_humans)
    humans = np.stack(np.broadcast_arrays(-6 + 0.5 * t[:, None] + j, 2.0 * j - 2 + 0 * t[:, None]), axis=2)
    visible = np.linalg.norm(humans - robot[:, None, :], axis=2) <= scenario.robot.sensing_range
    explanations = []
    if explain:
        rng = np.random.default_rng(0)
        for k in range(n_steps):
            if k % 4 == 3:
                explanations.append({})  # a step without explanation
                continue
            ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
            cand = robot[k] + 2.0 * np.c_[np.cos(ang), np.sin(ang)]
            risk = rng.random(16)
            expl = {
                "candidates": cand,
                "risk": risk,
                "chosen": cand[int(np.argmin(risk))],
                "global_path": np.linspace(robot[k], [8.0, 8.0], 6),
                "predicted_trajectory": robot[k] + np.linspace(0.1, 1.0, 8)[:, None] * [0.5, 0.3],
            }
            if k % 2 == 0:
                expl["rejected"] = risk > 0.6
            explanations.append(expl)
    return EpisodeTrace(
        scenario=scenario,
        method="synthetic",
        seed=0,
        episode=episode,
        outcome=outcome,
        collision_kind=None,
        dt=dt,
        robot_radius=0.3,
        human_radii=np.full(n_humans, 0.3),
        robot_goal=np.array([8.0, 8.0]),
        robot_positions=robot,
        robot_velocities=np.zeros_like(robot),
        human_positions=humans,
        human_velocities=np.zeros_like(humans),
        visible=visible,
        decision_ms=np.zeros(n_steps),
        fallbacks=np.zeros(n_steps, bool),
        min_step_distance=np.full(n_steps, 5.0),
        obstacle_centers=np.zeros((1, 2)),
        obstacle_radii=np.ones(1),
        explanations=explanations,
    )


def test_animate_with_explanations_writes_multi_frame_gif(tmp_path):
    path = render.animate_episode(synthetic_trace(), tmp_path / "ep.gif", fps=5)
    with Image.open(path) as im:
        assert im.format == "GIF"
        assert im.n_frames > 1
    assert [p.name for p in tmp_path.iterdir()] == ["ep.gif"]  # no temporary file left behind


def test_animate_without_explanations_and_without_humans(tmp_path):
    path = render.animate_episode(synthetic_trace(n_humans=0, explain=False), tmp_path / "ep.gif")
    with Image.open(path) as im:
        assert im.n_frames > 1


def test_long_episode_is_subsampled(tmp_path):
    fps, max_frames = 10, 20
    path = render.animate_episode(
        synthetic_trace(n_steps=400, explain=False), tmp_path / "ep.gif", fps=fps, max_frames=max_frames
    )
    with Image.open(path) as im:
        assert 1 < im.n_frames <= max_frames + fps  # the last frame is held about a second


@pytest.mark.parametrize("n_states, max_frames", [(1, 200), (2, 200), (101, 200), (801, 200), (801, 7)])
def test_frame_indices_cover_the_episode(n_states, max_frames):
    idx = render.frame_indices(n_states, max_frames)
    assert idx[0] == 0 and idx[-1] == n_states - 1
    assert len(idx) <= max(2, max_frames)
    assert np.all(np.diff(idx) > 0)


def test_draw_trajectory_writes_png(tmp_path):
    path = render.draw_trajectory(synthetic_trace(outcome="collision"), tmp_path / "traj.png")
    with Image.open(path) as im:
        assert im.format == "PNG"
        im.verify()


def test_compare_figure_with_traces_of_different_length(tmp_path):
    traces = {"a": synthetic_trace(n_steps=20), "b": synthetic_trace(n_steps=8, outcome="collision")}
    times = render.default_times(traces)
    assert len(times) == 3 and times[-1] == pytest.approx(traces["b"].time_s)
    path = render.compare_figure(traces, tmp_path / "cmp.png", times=[1.0, 3.0, 4.5])  # 4.5 s is after b ended
    with Image.open(path) as im:
        assert im.format == "PNG"


def test_compare_figure_rejects_different_episodes(tmp_path):
    traces = {"a": synthetic_trace(episode=0), "b": synthetic_trace(episode=1)}
    with pytest.raises(ValueError, match="same episode"):
        render.compare_figure(traces, tmp_path / "cmp.png")
    assert not (tmp_path / "cmp.png").exists()


def test_atomic_path_leaves_target_untouched_on_error(tmp_path):
    target = tmp_path / "out.json"
    target.write_text("old")
    from lrmpc.io import atomic_path  # the writer every picture goes through

    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("boom")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


def reshaped(trace: EpisodeTrace, size, start, goal) -> EpisodeTrace:
    """``trace`` moved into another arena: the robot walks from ``start`` towards ``goal``."""
    robot = dataclasses.replace(trace.scenario.robot, start=start, goal=goal)
    scenario = trace.scenario.replace(name=f"{size[0]:g}x{size[1]:g}", arena_size=size, robot=robot)
    path = np.linspace(start, goal, len(trace.robot_positions)) * 0.9
    return dataclasses.replace(trace, scenario=scenario, robot_positions=path, robot_goal=np.array(goal, float))


ARENAS = {
    "square": ((20.0, 20.0), (-8.0, -8.0), (8.0, 8.0)),
    "wide": ((30.0, 12.0), (-13.0, 0.0), (13.0, 0.0)),
    "tall": ((12.0, 30.0), (0.0, -13.0), (0.0, 13.0)),
}


@pytest.mark.parametrize("arena", ARENAS)
def test_gif_frames_are_large_and_keep_the_arena_aspect(tmp_path, arena):
    trace = reshaped(synthetic_trace(), *ARENAS[arena])
    path = render.animate_episode(trace, tmp_path / "ep.gif", max_frames=5)
    (width, height), rect, _ = render.animation_layout(trace)
    with Image.open(path) as im:
        assert im.size == (width, height) and max(im.size) >= 700
        assert width % 2 == 0 and height % 2 == 0
    ew, eh = render.arena_extent(trace)
    map_w, map_h = rect[2] * width, rect[3] * height
    assert map_w / map_h == pytest.approx(ew / eh, rel=0.02)  # the map's box has the arena's aspect
    assert max(map_w, map_h) >= 599  # and is most of the frame
    assert rect[1] > 0 and rect[1] + rect[3] < 1  # legend strip below, header strip above


def test_mp4_has_the_gif_frames(tmp_path):
    imageio = pytest.importorskip("imageio.v2")
    pytest.importorskip("imageio_ffmpeg")
    trace = reshaped(synthetic_trace(), *ARENAS["wide"])
    gif = render.animate_episode(trace, tmp_path / "ep.gif", max_frames=6, fps=4)
    mp4 = render.animate_episode(trace, tmp_path / "ep.mp4", max_frames=6, fps=4)
    with Image.open(gif) as im:
        gif_frames = []
        for k in range(im.n_frames):
            im.seek(k)
            gif_frames.append(np.asarray(im.convert("RGB"), float))
    with imageio.get_reader(mp4, format="FFMPEG") as reader:
        video = [np.asarray(f, float) for f in reader]
        assert reader.get_meta_data()["fps"] == pytest.approx(4)
    assert len(video) == 6 + 4  # frames plus the last held for a second
    assert len(gif_frames) == 6  # Pillow merges the held copies into one frame of longer duration
    assert video[0].shape == gif_frames[0].shape

    def changed(a, b):  # fraction of pixels that differ by more than codec and palette noise
        return (np.abs(a - b).max(axis=2) > 80).mean()

    for k, frame in enumerate(video[:6]):  # lossy codecs, the same pictures in the same order
        assert changed(frame, gif_frames[k]) < 0.002
        assert changed(frame, gif_frames[k]) < changed(frame, gif_frames[5 - k if k != 5 - k else 0])


def test_unknown_animation_suffix_is_a_value_error(tmp_path):
    with pytest.raises(ValueError, match="gif, mp4"):
        render.animate_episode(synthetic_trace(), tmp_path / "ep.avi")
    assert not list(tmp_path.iterdir())


def _box(artist, renderer):
    return artist.get_window_extent(renderer)


@pytest.mark.parametrize("arena", ARENAS)
def test_trajectory_figure_in_any_arena_shape(arena):
    """Legend off the map (the start visible), colour bar as tall as the map, title inside the figure."""
    trace = reshaped(synthetic_trace(), *ARENAS[arena])
    fig = render.trajectory_figure(trace)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    (ax,), (cax,) = fig.axes, fig.axes[0].child_axes
    map_box, legend_box = _box(ax, renderer), _box(ax.get_legend(), renderer)
    assert not map_box.overlaps(legend_box)
    start = ax.transData.transform(trace.robot_positions[0])
    assert map_box.contains(*start) and not legend_box.contains(*start)
    assert _box(cax, renderer).height == pytest.approx(map_box.height, abs=1.0)
    assert _box(cax, renderer).x0 >= map_box.x1
    ew, eh = render.arena_extent(trace)
    assert map_box.width / map_box.height == pytest.approx(ew / eh, rel=0.02)
    tight = fig.get_tightbbox(renderer).transformed(
        fig.dpi_scale_trans
    )  # what draw_trajectory saves: everything drawn, nothing cut
    for artist in (ax.title, ax.get_legend(), cax):
        box = _box(artist, renderer)
        assert tight.padded(1.0).contains(*box.min) and tight.padded(1.0).contains(*box.max)
