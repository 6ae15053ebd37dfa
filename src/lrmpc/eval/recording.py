"""Episode recordings as MCAP files with ROS 2 message types, for Foxglove, RViz and ``ros2 bag``.

:func:`write_mcap` turns an :class:`~lrmpc.eval.episode.EpisodeTrace` (run with ``explain=True`` to
include what the planner thought) into one ``.mcap`` file: CDR-encoded ROS 2 messages with their
message definitions embedded (profile ``ros2``), so no ROS installation is needed to write or read
it. All positions are in the world frame ``map`` (metres, z = 0 is the floor); every message is
stamped and logged at simulated time ``k * dt`` (nanoseconds from 0), which ``/clock`` publishes.

Topics (:data:`TOPICS`): per simulation instant ``k = 0 .. T`` (``T + 1`` messages each)

========================== ================================ ==========================================
``/clock``                 ``rosgraph_msgs/msg/Clock``      the simulated time
``/tf``                    ``tf2_msgs/msg/TFMessage``       ``map -> base_link`` (robot position, heading)
``/robot/pose``            ``geometry_msgs/msg/PoseStamped`` robot position; yaw = direction of motion
``/robot/velocity``        ``geometry_msgs/msg/TwistStamped`` robot velocity (m/s, world frame)
``/robot/markers``         ``visualization_msgs/msg/MarkerArray`` robot body, sensing-range circle, goal
``/humans``                ``visualization_msgs/msg/MarkerArray`` one cylinder per human (id = index),
                                                            green when sensed, red when not
``/obstacles``             ``visualization_msgs/msg/MarkerArray`` static obstacles and the arena's outline
========================== ================================ ==========================================

and per decision ``k = 0 .. T-1`` (``T`` messages each; planner topics only for planners whose
explanations hold the data):

============================== ================================ ======================================
``/planner/status``            ``std_msgs/msg/String``          JSON: fallback and its reason, decision
                                                                time (ms), MPC status, candidate counts
``/planner/global_path``       ``nav_msgs/msg/Path``            the global (Multi-RRT) path
``/planner/predicted_trajectory`` ``nav_msgs/msg/Path``         the MPC's predicted positions
``/planner/candidates``        ``visualization_msgs/msg/MarkerArray`` candidate waypoints coloured by
                                                                risk (green low .. red high, per decision),
                                                                rejected ones marked by filter, the chosen one
============================== ================================ ======================================

Marker namespaces in ``/planner/candidates``: ``candidates`` (a ``SPHERE_LIST``, one colour per
point), ``rejected/epistemic`` (magenta cubes: the Jensen-Renyi filter), ``rejected/aleatoric``
(grey cubes: the CVaR filter), ``rejected`` (grey cubes, when the planner gives no per-filter
verdict), ``chosen`` (a large green sphere).

The message definitions below are the ROS 2 Humble ones (comments and constants left out), written
in the concatenated ``ros2msg`` form that ``ros2 bag`` stores.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections import Counter
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from lrmpc.eval.episode import EpisodeTrace, explanation_points
from lrmpc.io import atomic_path

FRAME = "map"
ROBOT_FRAME = "base_link"
HUMAN_HEIGHT = 1.7  # m, cylinder height of a human marker
OBSTACLE_HEIGHT = 1.0  # m
CIRCLE_SEGMENTS = 48  # points on the sensing-range circle

# One entry per message type: its own fields, with every non-primitive type fully qualified.
_FIELDS = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec",
    "builtin_interfaces/Duration": "int32 sec\nuint32 nanosec",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "std_msgs/ColorRGBA": "float32 r\nfloat32 g\nfloat32 b\nfloat32 a",
    "std_msgs/String": "string data",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\ngeometry_msgs/Pose pose",
    "geometry_msgs/Twist": "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular",
    "geometry_msgs/TwistStamped": "std_msgs/Header header\ngeometry_msgs/Twist twist",
    "geometry_msgs/Transform": "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation",
    "geometry_msgs/TransformStamped": "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform",
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms",
    "nav_msgs/Path": "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses",
    "rosgraph_msgs/Clock": "builtin_interfaces/Time clock",
    "sensor_msgs/CompressedImage": "std_msgs/Header header\nstring format\nuint8[] data",
    "visualization_msgs/UVCoordinate": "float32 u\nfloat32 v",
    "visualization_msgs/MeshFile": "string filename\nuint8[] data",
    "visualization_msgs/Marker": (
        "std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\n"
        "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\n"
        "builtin_interfaces/Duration lifetime\nbool frame_locked\ngeometry_msgs/Point[] points\n"
        "std_msgs/ColorRGBA[] colors\nstring texture_resource\nsensor_msgs/CompressedImage texture\n"
        "visualization_msgs/UVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\n"
        "visualization_msgs/MeshFile mesh_file\nbool mesh_use_embedded_materials"
    ),
    "visualization_msgs/MarkerArray": "visualization_msgs/Marker[] markers",
}
_TYPE_RE = re.compile(r"^([A-Za-z0-9_]+/[A-Za-z0-9_]+)(?:\[\d*\])?\s", re.M)

# visualization_msgs/Marker type constants
SPHERE, CUBE, CYLINDER, LINE_STRIP, CUBE_LIST, SPHERE_LIST = 2, 1, 3, 4, 6, 7

TOPICS = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/robot/pose": "geometry_msgs/msg/PoseStamped",
    "/robot/velocity": "geometry_msgs/msg/TwistStamped",
    "/robot/markers": "visualization_msgs/msg/MarkerArray",
    "/humans": "visualization_msgs/msg/MarkerArray",
    "/obstacles": "visualization_msgs/msg/MarkerArray",
    "/planner/status": "std_msgs/msg/String",
    "/planner/global_path": "nav_msgs/msg/Path",
    "/planner/predicted_trajectory": "nav_msgs/msg/Path",
    "/planner/candidates": "visualization_msgs/msg/MarkerArray",
}
"""Topic -> ROS 2 message type of every topic a recording may hold."""


def message_definition(ros_type: str) -> str:
    """The concatenated ``ros2msg`` definition of ``ros_type`` (``pkg/msg/Name``): its fields, then
    each type it uses (depth first, once) after a ``====`` line and ``MSG: pkg/Name``."""
    pkg, _, name = ros_type.split("/")
    root = f"{pkg}/{name}"
    order: list[str] = []

    def visit(t: str) -> None:
        for dep in _TYPE_RE.findall(_FIELDS[t]):
            if dep not in order and dep != root:
                order.append(dep)
                visit(dep)

    visit(root)
    parts = [_FIELDS[root]] + [f"{'=' * 80}\nMSG: {dep}\n{_FIELDS[dep]}" for dep in order]
    return "\n".join(parts) + "\n"


# ---------------------------------------------------------------------------------------------- messages


def _time(t_ns: int) -> dict:
    return {"sec": t_ns // 1_000_000_000, "nanosec": t_ns % 1_000_000_000}


def _header(t_ns: int, frame: str = FRAME) -> dict:
    return {"stamp": _time(t_ns), "frame_id": frame}


def _point(p, z: float = 0.0) -> dict:
    return {"x": float(p[0]), "y": float(p[1]), "z": float(z)}


def _yaw(yaw: float) -> dict:
    return {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}


def _color(r: float, g: float, b: float, a: float = 1.0) -> dict:
    return {"r": float(r), "g": float(g), "b": float(b), "a": float(a)}


def _hex(color: str, a: float = 1.0) -> dict:
    color = color.lstrip("#")
    return _color(*(int(color[i : i + 2], 16) / 255 for i in (0, 2, 4)), a)


def _pose(p, z: float = 0.0, yaw: float = 0.0) -> dict:
    return {"position": _point(p, z), "orientation": _yaw(yaw)}


def _marker(t_ns: int, ns: str, mid: int, mtype: int, *, pose=None, scale=(1.0, 1.0, 1.0), color=None, **extra):
    return {
        "header": _header(t_ns),
        "ns": ns,
        "id": int(mid),
        "type": mtype,
        "action": 0,
        "pose": pose if pose is not None else _pose((0.0, 0.0)),
        "scale": {"x": float(scale[0]), "y": float(scale[1]), "z": float(scale[2])},
        "color": color if color is not None else _color(1, 1, 1),
        **extra,
    }


def _circle(center, radius: float, z: float = 0.05) -> list[dict]:
    a = np.linspace(0.0, 2 * np.pi, CIRCLE_SEGMENTS + 1)
    return [_point((center[0] + radius * math.cos(t), center[1] + radius * math.sin(t)), z) for t in a]


def _path(t_ns: int, points: np.ndarray) -> dict:
    return {"header": _header(t_ns), "poses": [{"header": _header(t_ns), "pose": _pose(p)} for p in points]}


def _risk_colors(risk: np.ndarray | None, n: int) -> list[dict]:
    """Green (lowest risk of the decision) to red (highest); orange when the risk is unknown."""
    if risk is None or len(risk) != n:
        return [_hex("#ff7f0e")] * n
    r = np.asarray(risk, float)
    finite = np.isfinite(r)
    lo, hi = (float(r[finite].min()), float(r[finite].max())) if finite.any() else (0.0, 1.0)
    u = np.where(finite, (r - lo) / (hi - lo) if hi > lo else 0.0, 1.0)
    return [_color(min(1.0, 2 * x), min(1.0, 2 * (1 - x)), 0.0) for x in u]


def _mask(expl: Mapping, key: str, n: int) -> np.ndarray | None:
    value = expl.get(key)
    if value is None:
        return None
    m = np.asarray(value, dtype=bool).reshape(-1)
    return m if m.shape[0] == n else None


def _candidate_markers(t_ns: int, expl: Mapping, z: float = 0.1) -> dict:
    cand = explanation_points(expl, "candidates")
    n = len(cand)
    risk = expl.get("risk")
    risk = None if risk is None else np.asarray(risk, float).reshape(-1)
    markers = [
        _marker(
            t_ns,
            "candidates",
            0,
            SPHERE_LIST,
            scale=(0.2, 0.2, 0.2),
            points=[_point(p, z) for p in cand],
            colors=_risk_colors(risk, n),
        )
    ]
    verdicts = {
        "rejected/epistemic": (_mask(expl, "epistemic_rejected", n), _hex("#d62ad6")),
        "rejected/aleatoric": (_mask(expl, "aleatoric_rejected", n), _hex("#8c8c8c")),
    }
    if all(m is None for m, _ in verdicts.values()):
        verdicts = {"rejected": (_mask(expl, "rejected", n), _hex("#8c8c8c"))}
    for i, (ns, (mask, color)) in enumerate(verdicts.items(), start=1):
        pts = cand[mask] if mask is not None else np.empty((0, 2))
        markers.append(
            _marker(
                t_ns, ns, i, CUBE_LIST, scale=(0.12, 0.12, 0.12), color=color, points=[_point(p, z + 0.2) for p in pts]
            )
        )
    chosen = explanation_points(expl, "chosen")
    markers.append(
        _marker(
            t_ns,
            "chosen",
            9,
            SPHERE,
            pose=_pose(chosen[0] if len(chosen) else (0.0, 0.0), z),
            scale=(0.35, 0.35, 0.35),
            color=_hex("#00a651", 1.0 if len(chosen) else 0.0),
        )
    )
    return {"markers": markers}


def _status(trace: EpisodeTrace, k: int, expl: Mapping) -> dict:
    status = {
        "step": k,
        "fallback": bool(trace.fallbacks[k]) if k < len(trace.fallbacks) else False,
        "fallback_reason": trace.fallback_reasons[k] if k < len(trace.fallback_reasons) else None,
        "decision_ms": float(trace.decision_ms[k]),
    }
    for key in ("mpc_status", "mpc_fallback", "filter_fallback", "chosen_index"):
        if key in expl:
            status[key] = expl[key]
    cand = explanation_points(expl, "candidates")
    if len(cand):
        status["n_candidates"] = len(cand)
        rejected = _mask(expl, "rejected", len(cand))
        if rejected is not None:
            status["n_rejected"] = int(rejected.sum())
    return {"data": json.dumps(status, default=_plain)}


def _plain(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return str(obj)


# ---------------------------------------------------------------------------------------------- writer


def require_mcap() -> None:
    """Raise ``ImportError`` naming the extra when the MCAP writer is not installed (call it before
    running anything, so that a missing package is a one-line user error)."""
    import importlib.util

    if importlib.util.find_spec("mcap_ros2") is None:
        raise ImportError("MCAP output needs the mcap-ros2-support package: pip install 'lrmpc[mcap]'")


def write_mcap(trace: EpisodeTrace, path: str | os.PathLike) -> dict[str, int]:
    """Write ``trace`` to ``path`` (atomically) as an MCAP file of ROS 2 messages; return the number
    of messages per topic (see the module docstring for the topics, types and time base)."""
    from mcap_ros2.writer import Writer

    path = Path(path)
    counts: Counter[str] = Counter()
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        writer = Writer(fh)
        schemas = {}

        def publish(topic: str, message: dict, t_ns: int) -> None:
            ros_type = TOPICS[topic]
            if ros_type not in schemas:
                schemas[ros_type] = writer.register_msgdef(ros_type, message_definition(ros_type))
            writer.write_message(topic, schemas[ros_type], message, log_time=t_ns, publish_time=t_ns)
            counts[topic] += 1

        writer.add_metadata(
            "lrmpc_episode",
            {
                "method": trace.method,
                "scenario": trace.scenario.name,
                "seed": str(trace.seed),
                "episode": str(trace.episode),
                "outcome": trace.outcome,
                "collision_kind": str(trace.collision_kind),
                "dt_s": repr(trace.dt),
                "time_s": repr(trace.time_s),
            },
        )
        _write_states(trace, publish)
        _write_decisions(trace, publish)
        writer.finish()
    return dict(counts)


def _write_states(trace: EpisodeTrace, publish) -> None:
    """Every instant's clock, robot transform, pose and velocity, and the markers of the robot, the
    humans and the world, through ``publish(topic, message, t_ns)``."""
    rp, rv = trace.robot_positions, trace.robot_velocities
    xmin, ymin, xmax, ymax = trace.scenario.bounds
    outline = [_point(p, 0.02) for p in ((xmin, ymin), (xmax, ymin), (xmax, ymax), (xmin, ymax), (xmin, ymin))]
    yaw = 0.0
    for k in range(len(rp)):
        t_ns = int(round(k * trace.dt * 1e9))
        if np.linalg.norm(rv[k]) > 1e-6:  # heading of the last motion; kept while standing
            yaw = math.atan2(rv[k][1], rv[k][0])
        publish("/clock", {"clock": _time(t_ns)}, t_ns)
        tf = {
            "header": _header(t_ns),
            "child_frame_id": ROBOT_FRAME,
            "transform": {"translation": _point(rp[k]), "rotation": _yaw(yaw)},
        }
        publish("/tf", {"transforms": [tf]}, t_ns)
        publish("/robot/pose", {"header": _header(t_ns), "pose": _pose(rp[k], 0.0, yaw)}, t_ns)
        twist = {"linear": _point(rv[k]), "angular": _point((0.0, 0.0))}
        publish("/robot/velocity", {"header": _header(t_ns), "twist": twist}, t_ns)
        publish("/robot/markers", {"markers": _robot_markers(trace, k, t_ns, yaw)}, t_ns)
        publish("/humans", {"markers": _human_markers(trace, k, t_ns)}, t_ns)
        publish("/obstacles", {"markers": _world_markers(trace, t_ns, outline)}, t_ns)


def _robot_markers(trace: EpisodeTrace, k: int, t_ns: int, yaw: float) -> list[dict]:
    """The robot (heading ``yaw`` rad), its sensing range and its goal at instant ``k``."""
    rp = trace.robot_positions
    return [
        _marker(
            t_ns,
            "robot",
            0,
            CYLINDER,
            pose=_pose(rp[k], 0.25, yaw),
            scale=(2 * trace.robot_radius, 2 * trace.robot_radius, 0.5),
            color=_hex("#f2c14e"),
        ),
        _marker(
            t_ns,
            "sensing_range",
            1,
            LINE_STRIP,
            scale=(0.05, 0.0, 0.0),
            color=_hex("#4d4d4d"),
            points=_circle(rp[k], trace.scenario.robot.sensing_range),
        ),
        _marker(
            t_ns, "goal", 2, SPHERE, pose=_pose(trace.robot_goal, 0.2), scale=(0.4, 0.4, 0.4), color=_hex("#d62728")
        ),
    ]


def _human_markers(trace: EpisodeTrace, k: int, t_ns: int) -> list[dict]:
    """Every human at instant ``k``, green when sensed, red when not."""
    return [
        _marker(
            t_ns,
            "humans",
            j,
            CYLINDER,
            pose=_pose(trace.human_positions[k, j], HUMAN_HEIGHT / 2),
            scale=(2 * trace.human_radii[j], 2 * trace.human_radii[j], HUMAN_HEIGHT),
            color=_hex("#2ca02c" if trace.visible[k, j] else "#d62728", 0.8),
        )
        for j in range(trace.n_humans)
    ]


def _world_markers(trace: EpisodeTrace, t_ns: int, outline: list) -> list[dict]:
    """The static obstacles and the arena's ``outline`` (points)."""
    world = [
        _marker(
            t_ns,
            "obstacles",
            i,
            CYLINDER,
            pose=_pose(c, OBSTACLE_HEIGHT / 2),
            scale=(2 * r, 2 * r, OBSTACLE_HEIGHT),
            color=_hex("#9e9e9e"),
        )
        for i, (c, r) in enumerate(zip(trace.obstacle_centers, trace.obstacle_radii))
    ]
    world.append(_marker(t_ns, "arena", 0, LINE_STRIP, scale=(0.05, 0.0, 0.0), color=_hex("#4d4d4d"), points=outline))
    return world


def _write_decisions(trace: EpisodeTrace, publish) -> None:
    explanations = trace.explanations or []
    for k in range(trace.n_steps):
        t_ns = int(round(k * trace.dt * 1e9))
        expl = explanations[k] if k < len(explanations) and isinstance(explanations[k], Mapping) else {}
        publish("/planner/status", _status(trace, k, expl), t_ns)
        if "global_path" in expl:
            publish("/planner/global_path", _path(t_ns, explanation_points(expl, "global_path")), t_ns)
        if "predicted_trajectory" in expl:
            predicted = np.vstack([trace.robot_positions[k], explanation_points(expl, "predicted_trajectory")])
            publish("/planner/predicted_trajectory", _path(t_ns, predicted), t_ns)
        if "candidates" in expl:
            publish("/planner/candidates", _candidate_markers(t_ns, expl), t_ns)


# ---------------------------------------------------------------------------------------------- benchmark

RECORDINGS_DIR = "recordings"


def recording_path(out: str | os.PathLike, method: str, scenario: str, episode: int) -> Path:
    """Where ``lrmpc benchmark --mcap-episodes`` puts an episode: ``OUT/recordings/METHOD/SCENARIO/episode-K.mcap``."""
    return Path(out) / RECORDINGS_DIR / method / scenario / f"episode-{episode}.mcap"


def record_benchmark_episodes(plan, out: str | os.PathLike, k: int, records=()) -> tuple[list[Path], list[str]]:
    """Record episodes ``0 .. k-1`` of every (method, scenario) cell of a benchmark ``plan``
    (:class:`~lrmpc.eval.runner.BenchmarkPlan`) as MCAP files under ``out`` (:func:`recording_path`).

    Each episode is run again in this process, with ``explain=True`` and the plan's seed, faults,
    decision budget and method overrides: an episode is a function of these, so the recording shows
    the episode of the benchmark's record (``metadata lrmpc_episode.outcome`` can be compared with it;
    a planner whose decisions depend on wall time under a decision budget may differ).
    Returns the paths written and, for every recorded episode whose outcome differs from its record
    in ``records`` (the benchmark's episode records), a line saying so.
    """
    from lrmpc.eval.episode import run_episode
    from lrmpc.planning.registry import make_planner

    outcomes = {(r.get("method"), r.get("scenario"), r.get("episode")): r.get("outcome") for r in records}
    written, mismatches = [], []
    for scenario in plan.scenarios:
        for method in plan.methods:
            for episode in range(min(k, plan.episodes)):
                trace = run_episode(
                    make_planner(method, **plan.method_overrides.get(method, {})),
                    scenario,
                    seed=plan.seed,
                    episode=episode,
                    explain=True,
                    faults=plan.faults,
                    decision_budget_ms=plan.decision_budget_ms,
                )
                path = recording_path(out, method, scenario.name, episode)
                path.parent.mkdir(parents=True, exist_ok=True)
                write_mcap(trace, path)
                written.append(path)
                recorded = outcomes.get((method, scenario.name, episode))
                if recorded is not None and recorded != trace.outcome:
                    mismatches.append(
                        f"{path}: outcome {trace.outcome}, the benchmark's record of this episode says {recorded}"
                    )
    return written, mismatches
