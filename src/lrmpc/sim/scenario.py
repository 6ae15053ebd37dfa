"""Scenario configuration: the paper's four scenarios and scenarios loaded from YAML/JSON files.

Every default lives here (or in the human-model config dataclasses this module nests).
The defaults are the paper's (Sec. IV-B) where it gives them; the arena size, which the
paper does not give, is chosen to match its reported path lengths of 25-30 m.
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path

from lrmpc.checks import ConfigError
from lrmpc.sim.humans import OrcaCrowdConfig, ReplayConfig, SocialForceConfig
from lrmpc.sim.layouts import CrowdLayoutConfig
from lrmpc.sim.scenario_checks import ScenarioError, validate_scenario  # noqa: F401  (ScenarioError re-exported)


@dataclass(frozen=True)
class ObstacleConfig:
    """A static circular obstacle: ``center`` (x, y) m and ``radius`` m."""

    center: tuple[float, float] = (0.0, 0.0)
    radius: float = 1.0


@dataclass(frozen=True)
class RobotConfig:
    """The robot: start/goal (m), body radius (m), max speed (m/s), sensing range (m, centre to centre)."""

    start: tuple[float, float] = (-8.0, -8.0)
    goal: tuple[float, float] = (8.0, 8.0)
    radius: float = 0.3
    v_max: float = 1.0
    sensing_range: float = 5.0
    goal_tolerance: float = 0.3


@dataclass(frozen=True)
class CrowdConfig:
    """The crowd: size range (inclusive), body radius, max/preferred speed, motion model, awareness.

    ``model``: ``"sf"`` (social force), ``"orca"`` or ``"replay"`` (a recorded crowd,
    :mod:`lrmpc.sim.humans.replay`: ``file`` names the recording, ``reactive`` lets its humans
    deviate from the robot, ``replay`` holds the replay and episode settings; ``n_humans``,
    ``v_pref``, ``v_max``, ``goal_tolerance`` and ``aware`` are then unused: the recording decides).
    ``aware``: humans treat the robot as one more agent and avoid it; otherwise they ignore it.
    ``clearance``: min distance (m, centre to centre) of every human start and goal at t=0 from the
    robot's start and goal (replay: of every human from the robot's start at the start time).
    ``goal_tolerance``: a human within it of its goal draws a new goal (``at_goal: redraw``, the
    paper's) or keeps heading for it, staying there (``at_goal: stay``, CrowdNav's).
    ``layout``: where the humans start and head (:mod:`lrmpc.sim.layouts`: ``uniform`` in the arena,
    or CrowdNav's ``circle`` / ``square`` crossing).
    """

    n_humans: tuple[int, int] = (5, 30)
    radius: float = 0.3
    v_max: float = 1.0
    v_pref: float = 1.0
    model: str = "sf"
    aware: bool = True
    clearance: float = 1.0
    goal_tolerance: float = 0.3
    social_force: SocialForceConfig = field(default_factory=SocialForceConfig)
    orca: OrcaCrowdConfig = field(default_factory=OrcaCrowdConfig)
    file: str | None = None
    reactive: bool = False
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    layout: CrowdLayoutConfig = field(default_factory=CrowdLayoutConfig)
    at_goal: str = "redraw"


@dataclass(frozen=True)
class ScenarioConfig:
    """A complete scenario. ``arena_size`` (width, height) m, centred at the origin; ``dt`` s; ``time_limit`` s.

    ``walls``: the arena is walled (social-force humans are pushed off its walls) and the robot knows
    it as its map (``Observation.bounds``). False: open space, no walls and no known map
    (``Observation.bounds`` is None); ``arena_size`` then only bounds where uniform layouts place
    people and frames the drawings.
    """

    name: str = "custom"
    arena_size: tuple[float, float] = (20.0, 20.0)
    dt: float = 0.25
    time_limit: float = 200.0
    robot: RobotConfig = field(default_factory=RobotConfig)
    crowd: CrowdConfig = field(default_factory=CrowdConfig)
    obstacles: tuple[ObstacleConfig, ...] = ()
    walls: bool = True

    def __post_init__(self):
        validate_scenario(self)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """The arena ``(xmin, ymin, xmax, ymax)`` m (``arena_size`` centred at the origin)."""
        w, h = self.arena_size
        return (-w / 2, -h / 2, w / 2, h / 2)

    @property
    def max_steps(self) -> int:
        return int(round(self.time_limit / self.dt))

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def replace(self, **changes) -> ScenarioConfig:
        return dataclasses.replace(self, **changes)


PAPER_OBSTACLE = ObstacleConfig(center=(0.0, 0.0), radius=1.0)

#: the paper's four scenarios (what ``--scenarios all`` runs)
SCENARIO_NAMES = ("free-aware", "obstacle-aware", "free-unaware", "obstacle-unaware")
#: CrowdNav's test scenarios (Chen et al., ICRA 2019), see :func:`crowdnav_scenario` and docs/crowdnav.md
CROWDNAV_NAMES = ("crowdnav-circle", "crowdnav-square")
#: every built-in scenario name
BUILTIN_NAMES = SCENARIO_NAMES + CROWDNAV_NAMES
#: the sensing range (m) of the CrowdNav presets: every circle-crossing human (within 4.71 m of the centre)
#: is inside it while the robot is within 5.29 m of the centre, every square-crossing one (7.07 m) within
#: 2.93 m (CrowdNav's robot observes every human; the planners here scale their look-ahead by it)
CROWDNAV_SENSING_RANGE = 10.0


def crowdnav_scenario(kind: str) -> ScenarioConfig:
    """CrowdNav's test protocol (``crowd_nav/configs/env.config`` and ``crowd_sim`` of
    vita-epfl/CrowdNav) with the ``"circle"`` or ``"square"`` crossing layout: 5 ORCA humans
    (radius 0.3 m, preferred speed 1 m/s) that do not see the robot and stay at their goals, each
    placed ``discomfort_dist`` 0.2 m clear; circle radius 4 m with 1 m position noise, square width
    10 m; robot radius 0.3 m, 1 m/s, from (0, -4) to (0, 4), done within its radius of the goal;
    ``time_step`` 0.25 s; 24 s (their ``time_limit`` 25 ends an episode at ``global_time >= 24``);
    their ORCA (neighbour distance 10 m, 10 neighbours, time horizons 5 s, radius + 0.01 m, no
    noise, a unit preferred velocity shortened inside 1 m of the goal); open space. Every value and
    what differs: docs/crowdnav.md."""
    orca = OrcaCrowdConfig(
        neighbor_dist=10.0,
        max_neighbors=10,
        time_horizon=5.0,
        time_horizon_obst=5.0,
        pref_noise=0.0,
        radius_margin=0.01,
        arrival_time=1.0,
    )
    crowd = CrowdConfig(
        n_humans=(5, 5),
        radius=0.3,
        v_max=1.0,
        v_pref=1.0,
        model="orca",
        aware=False,
        orca=orca,
        layout=CrowdLayoutConfig(kind=kind, radius=4.0, noise=1.0, width=10.0, gap=0.2),
        at_goal="stay",
    )
    robot = RobotConfig(start=(0.0, -4.0), goal=(0.0, 4.0), radius=0.3, sensing_range=CROWDNAV_SENSING_RANGE)
    name, size = f"crowdnav-{kind}", (12.0, 12.0)  # v_max 1 m/s and goal tolerance 0.3 m: the defaults
    return ScenarioConfig(name=name, arena_size=size, dt=0.25, time_limit=24.0, robot=robot, crowd=crowd, walls=False)


def builtin_scenario(name: str) -> ScenarioConfig:
    """A built-in scenario: one of the paper's four (Tables I-IV), ``{free,obstacle}-{aware,unaware}``,
    or CrowdNav's ``crowdnav-circle`` / ``crowdnav-square`` (:func:`crowdnav_scenario`)."""
    if name in CROWDNAV_NAMES:
        return crowdnav_scenario(name.split("-")[1])
    if name not in SCENARIO_NAMES:
        raise ScenarioError(f"unknown scenario {name!r}; known: {', '.join(BUILTIN_NAMES)} or a .yaml/.json file")
    layout, awareness = name.split("-")
    obstacles = (PAPER_OBSTACLE,) if layout == "obstacle" else ()
    return ScenarioConfig(name=name, obstacles=obstacles, crowd=CrowdConfig(aware=awareness == "aware"))


def load_scenario(spec: str | Path) -> ScenarioConfig:
    """A built-in scenario by name, or a scenario from a YAML/JSON file (missing fields take defaults)."""
    text_spec = str(spec)
    if text_spec in BUILTIN_NAMES:
        return builtin_scenario(text_spec)
    path = Path(text_spec)
    if path.suffix.lower() not in (".yaml", ".yml", ".json"):
        return builtin_scenario(text_spec)  # raises the "unknown scenario" error
    if not path.is_file():
        raise ScenarioError(f"scenario file not found: {path}")
    try:
        if path.suffix.lower() == ".json":
            data = json.loads(path.read_text())
        else:
            import yaml

            data = yaml.safe_load(path.read_text())
    except Exception as exc:  # parse errors of either format
        mark, problem = getattr(exc, "problem_mark", None), getattr(exc, "problem", None)
        if mark is not None and problem:  # YAML: one line with the position instead of a multi-line excerpt
            why = f"{problem} at line {mark.line + 1}, column {mark.column + 1}"
        else:
            why = " ".join(str(exc).split())
        raise ScenarioError(f"cannot parse scenario file {path}: {why}") from exc
    if not isinstance(data, dict):
        raise ScenarioError(f"scenario file {path} must contain a mapping at the top level")
    data.setdefault("name", path.stem)
    return scenario_from_dict(data, base_dir=path.parent)


def scenario_from_dict(data: dict, base_dir: str | Path | None = None) -> ScenarioConfig:
    """Build a :class:`ScenarioConfig` from plain data, with errors naming the field (e.g. ``crowd.radius``).

    A replay crowd (``crowd.model: replay``) is resolved here, so that the result (and what
    ``lrmpc scenario`` prints) says everything: ``crowd.file`` relative to ``base_dir`` (the scenario
    file's folder; the current directory by default) becomes an absolute path; the recording is read
    (format errors name the file and row); ``crowd.replay.offset`` defaults to minus the centre of
    the recording's extent and ``arena_size`` to the extent's size (rounded up to 0.1 m); giving
    both ``robot.start`` and ``robot.goal`` sets ``crowd.replay.robot_layout: given``.
    """
    if isinstance(data, dict):
        data = _resolve_replay(data, Path(base_dir) if base_dir is not None else Path.cwd())
    return _build(ScenarioConfig, data, "")


def _resolve_replay(data: dict, base_dir: Path) -> dict:
    from lrmpc.sim.humans.replay import RecordingError, load_recording

    crowd = data.get("crowd")
    if not isinstance(crowd, dict) or crowd.get("model") != "replay":
        return data
    file = crowd.get("file")
    if not isinstance(file, str) or not file.strip():
        raise ScenarioError("crowd.file: a replay crowd needs the path of its recording, e.g. file: biwi_eth.txt")
    path = Path(file).expanduser()
    path = (path if path.is_absolute() else base_dir / path).resolve()
    replay = crowd.get("replay", {})
    if not isinstance(replay, dict):
        raise ScenarioError(f"crowd.replay: expected a mapping, got {type(replay).__name__}")
    replay = dict(replay)
    period = replay.get("frame_period", ReplayConfig.frame_period)
    if isinstance(period, bool) or not isinstance(period, (int, float)) or not period > 0:
        raise ScenarioError(f"crowd.replay.frame_period must be a positive number of seconds, got {period!r}")
    try:
        rec = load_recording(path, float(period))
    except RecordingError as exc:
        raise ScenarioError(f"crowd.file: {exc}") from exc
    if replay.get("offset") is None:
        replay["offset"] = [-rec.center[0], -rec.center[1]]
    robot = data.get("robot", {})
    if isinstance(robot, dict) and "robot_layout" not in replay and ("start" in robot or "goal" in robot):
        if not ("start" in robot and "goal" in robot):
            raise ScenarioError(
                "robot.start, robot.goal: give both or neither for a replay crowd (neither: drawn per episode)"
            )
        replay["robot_layout"] = "given"
    out = {**data, "crowd": {"aware": bool(crowd.get("reactive", False)), **crowd, "file": str(path), "replay": replay}}
    if "arena_size" not in data:
        x0, y0, x1, y1 = rec.extent
        out["arena_size"] = [math.ceil((x1 - x0) * 10 - 1e-9) / 10, math.ceil((y1 - y0) * 10 - 1e-9) / 10]
    return out


def _build(cls, data, prefix: str):
    if not isinstance(data, dict):
        raise ScenarioError(f"{prefix.rstrip('.') or 'scenario'}: expected a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - fields
    if unknown:
        raise ScenarioError(f"unknown field {prefix}{sorted(unknown)[0]}; allowed: {', '.join(sorted(fields))}")
    kwargs = {key: _convert(hints[key], value, f"{prefix}{key}") for key, value in data.items()}
    try:
        return cls(**kwargs)
    except ScenarioError:
        raise
    except ConfigError as exc:  # a nested config's own check: named by its path in the file
        if exc.owner == cls.__name__:
            raise ScenarioError(f"{prefix}{exc.field} must be {exc.requirement}, got {exc.value!r}") from exc
        raise ScenarioError(f"{prefix.rstrip('.') or 'scenario'}: {exc}") from exc
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"{prefix.rstrip('.') or 'scenario'}: {exc}") from exc


def _convert(hint, value, name: str):
    origin = typing.get_origin(hint)
    if dataclasses.is_dataclass(hint):
        return _build(hint, value, name + ".")
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, (list, tuple)):
            raise ScenarioError(f"{name}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{name}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ScenarioError(f"{name}: expected {len(args)} values, got {len(value)}")
        return tuple(_convert(a, v, f"{name}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
    if origin in (typing.Union, types.UnionType):
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ScenarioError(f"{name}: expected true/false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{name}: expected an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{name}: expected a number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ScenarioError(f"{name}: expected a string, got {value!r}")
        return value
    return value
