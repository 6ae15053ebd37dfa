"""The vectorised crowd simulator: robot + humans + static circles, one ``step`` per ``dt``.

An episode is a pure function of ``(scenario, seed, episode)``: every method meets exactly the
same crowd. Randomness is split into independent streams (layout, goal redraws, model noise) so
that what the robot does never changes which random numbers the crowd draws.
"""

from __future__ import annotations

import contextlib
import copy
import math
import sys
from operator import attrgetter

import numpy as np

from lrmpc.sim.geometry import integrate_single_integrator
from lrmpc.sim.humans import OrcaCrowd
from lrmpc.sim.humans._sf_kernel import (
    HIT_HUMAN,
    HIT_OBSTACLE,
    MIN_H,
    N_COUNTERS,
    N_REACHED,
    POOL_CURSOR,
    POOL_FILL,
    POOL_LOW,
    REACHED,
    REDRAW_LEFT,
    compiled_crowd_step,
    crowd_header,
    crowd_world,
    social_force_step,
    within_range,
    world_parts,
)
from lrmpc.sim.layouts import crossing_layout, uniform_geometry, uniform_points
from lrmpc.sim.scenario import ScenarioConfig
from lrmpc.sim.types import HumanArrays, Observation, RobotState, StaticObstacles

OUTCOMES = ("success", "collision", "timeout")


class SimulationError(RuntimeError):
    """The simulator cannot set up or continue an episode (e.g. no room for the crowd)."""


class StepResult:
    """What one step produced. ``outcome`` is None while the episode runs. ``collision_kind`` is
    ``"human"`` or ``"obstacle"`` on a collision; ``min_human_distance`` is the smallest centre
    distance m to any human reached during the step (swept), inf if none. A plain class with slots:
    :meth:`CrowdSim.step` fills the last step's result again when nothing else holds it, or a new one."""

    __slots__ = ("outcome", "collision_kind", "min_human_distance")

    def __init__(self, outcome: str | None, collision_kind: str | None, min_human_distance: float):
        self.outcome, self.collision_kind, self.min_human_distance = outcome, collision_kind, min_human_distance

    def __repr__(self) -> str:
        return f"StepResult({self.outcome!r}, {self.collision_kind!r}, {self.min_human_distance!r})"


_new_object, _ndarray, _asarray, _FLOAT, _hypot = object.__new__, np.ndarray, np.asarray, np.dtype(float), math.hypot
_refcount = sys.getrefcount  # of an attribute: 2 when only the attribute holds the object


def episode_rngs(seed: int, episode: int) -> tuple[np.random.Generator, ...]:
    """Independent generators (layout, goal redraws, model noise) for one episode."""
    if seed < 0 or episode < 0:
        raise ValueError(f"seed and episode must be >= 0, got seed={seed}, episode={episode}")
    children = np.random.SeedSequence([int(seed), int(episode)]).spawn(3)
    return tuple(np.random.default_rng(c) for c in children)


def _state_property(name: str, doc: str, part: int | None = None) -> property:
    """A public attribute of :class:`CrowdSim` that the compiled step reads from its buffers: assigning
    one makes the next :meth:`CrowdSim.step` rebuild them from the attributes. ``part`` marks the moving
    state that every step leaves in a new slot of its state block (0: the humans' positions, 1: their
    velocities, 2: the robot's position, 3: its velocity): its array, a view of that slot, is made when
    first read."""
    private = "_" + name

    def assign(self, value):
        setattr(self, private, value)  # not through __dict__, which slows every attribute lookup after it
        self._world, self._slots = None, 0

    if part is None:
        return property(attrgetter(private), assign, doc=doc)

    def view(self):
        value = getattr(self, private)
        if value is None:  # the state the last step left, not read yet
            value = self._block[self._slot - 1, self._rows[part]]
            setattr(self, private, value)
        return value

    return property(view, assign, doc=doc)


_MOVING = ("human_positions", "human_velocities", "robot_position", "robot_velocity")  # parts 0..3

# Slots per state block of the step (:meth:`CrowdSim._next_block`).
_BLOCK_SLOTS = 64


class CrowdSim:
    """One episode of a scenario. State is held in arrays (no per-human objects):

    ``robot_position``/``robot_velocity`` (2,), ``human_positions``/``human_velocities``/
    ``human_goals`` (N, 2), ``human_radii``/``human_v_pref`` (N,). Use :meth:`observe` for what the
    robot senses and :meth:`step` to advance by ``scenario.dt`` with a commanded robot velocity.

    Every step leaves new arrays in ``robot_position``, ``robot_velocity``, ``human_positions`` and
    ``human_velocities`` (the previous ones keep their values). The state may be assigned or changed in
    place between steps; the step reads it as it then is.
    """

    robot_position = _state_property("robot_position", "The robot's position (2,) m.", 2)
    robot_velocity = _state_property("robot_velocity", "The robot's velocity (2,) m/s: the last command, clipped.", 3)
    human_positions = _state_property("human_positions", "The humans' positions (N, 2) m.", 0)
    human_velocities = _state_property("human_velocities", "The humans' velocities (N, 2) m/s.", 1)
    robot_goal = _state_property("robot_goal", "The robot's goal (2,) m.")
    human_goals = _state_property("human_goals", "The humans' goals (N, 2) m (NaN: none, a recording moves them).")
    human_radii = _state_property("human_radii", "The humans' radii (N,) m.")
    human_v_pref = _state_property("human_v_pref", "The humans' preferred speeds (N,) m/s.")
    obstacles = _state_property("obstacles", "The static circles (:class:`StaticObstacles`).")

    def __init__(self, scenario: ScenarioConfig, *, seed: int = 0, episode: int = 0):
        self.scenario = scenario
        self.seed, self.episode = int(seed), int(episode)
        layout_rng, self._goal_rng, self._noise_rng = episode_rngs(self.seed, self.episode)
        r, c = scenario.robot, scenario.crowd
        self.dt = scenario.dt
        self.obstacles = StaticObstacles(
            np.array([o.center for o in scenario.obstacles], float).reshape(-1, 2),
            np.array([o.radius for o in scenario.obstacles], float),
        )
        self._replay = None
        if c.model == "replay":  # a recorded crowd: the episode fixes start, goal and time limit
            scenario = self._init_replay(scenario, layout_rng)
            r = scenario.robot
        self.robot_position = np.array(r.start, float)
        self.robot_velocity = np.zeros(2)
        self.robot_goal = np.array(r.goal, float)
        if self._replay is not None:
            n = self._replay.n
            self.human_positions, self.human_velocities = self._replay.state(0)
            self.human_goals = np.full((n, 2), np.nan)  # no goals: the recording decides
        else:
            n = int(layout_rng.integers(c.n_humans[0], c.n_humans[1] + 1))
            self.human_positions, self.human_goals = self._place_humans(n, layout_rng)
            self.human_velocities = np.zeros((n, 2))
        self.human_radii = np.full(n, c.radius)
        self.human_v_pref = np.full(n, c.v_pref)
        self.steps = 0
        self.outcome: str | None = None
        self.collision_kind: str | None = None
        self._no_sources = (np.zeros((0, 2)), np.zeros(0))
        self._robot_radius_row = np.array([r.radius])
        self._human_tol2 = c.goal_tolerance**2
        self._orca = None
        self._max_steps = scenario.max_steps
        self._geometry = uniform_geometry(scenario)
        self._robot_v_max = r.v_max
        # the compiled step's buffers (see _sf_kernel.crowd_step), built by _rebuild at the first step:
        # the world vector, the block of state slots and its views, the goal-redraw pool and its counters
        self._moved_by_model = c.model in ("orca", "replay")
        mode = 2 if self._moved_by_model else int(bool(c.aware))
        self._header = crowd_header(scenario, mode, len(self._geometry[3]), self._geometry[0], self._geometry[1])
        self._world = self._block = None
        self._slot = self._slots = 0
        self._result = None  # the last step's StepResult
        self._counters = np.zeros(N_COUNTERS)  # the goal pool's cursor and fill, ... (see crowd_world)
        self._pool = np.empty((max(512, 4 * n + 16), 2))
        if c.model == "orca":
            self._orca = OrcaCrowd(
                c.orca,
                self.dt,
                self.human_radii,
                c.v_max,
                self.human_positions,
                self.obstacles.centers,
                self.obstacles.radii,
                r.radius if c.aware else None,
            )

    def _place_humans(self, n: int, layout_rng) -> tuple[np.ndarray, np.ndarray]:
        """Starts and goals ``(n, 2)`` of the scenario's layout (:mod:`lrmpc.sim.layouts`)."""
        s, c = self.scenario, self.scenario.crowd
        with self._layout_errors():
            if c.layout.kind != "uniform":
                return crossing_layout(
                    c.layout, n, c.radius, self.robot_position, self.robot_goal, s.robot.radius, layout_rng
                )
            anchors = np.stack([self.robot_position, self.robot_goal])
            starts = uniform_points(layout_rng.random, n, s, anchors, c.clearance, 2 * c.radius + 0.1, "start")
            return starts, uniform_points(layout_rng.random, n, s, anchors, c.clearance, 2 * c.radius + 0.1, "goal")

    @contextlib.contextmanager
    def _layout_errors(self):
        """A layout that cannot place its humans (``ValueError``) as a :class:`SimulationError` naming
        the scenario."""
        try:
            yield
        except ValueError as exc:
            raise SimulationError(f"scenario {self.scenario.name!r}: {exc}") from exc

    def _init_replay(self, scenario: ScenarioConfig, layout_rng) -> ScenarioConfig:
        """Draw the replay episode and make ``self.scenario`` the episode's own (its robot start,
        goal and time limit), see :mod:`lrmpc.sim.humans.replay`."""
        import dataclasses

        from lrmpc.sim.humans.replay import ReplayCrowd, load_recording, sample_episode

        rec = load_recording(scenario.crowd.file, scenario.crowd.replay.frame_period)
        ep = sample_episode(rec, scenario, layout_rng)
        robot = dataclasses.replace(scenario.robot, start=ep.start, goal=ep.goal)
        replay = dataclasses.replace(
            scenario.crowd.replay, start_time=ep.start_time, robot_layout="given", time_factor=None
        )
        offset = replay.offset if replay.offset is not None else (-rec.center[0], -rec.center[1])
        crowd = dataclasses.replace(scenario.crowd, replay=dataclasses.replace(replay, offset=offset))
        self.scenario = scenario.replace(robot=robot, crowd=crowd, time_limit=ep.time_limit)
        self._replay = ReplayCrowd(self.scenario, ep, rec)
        return self.scenario

    @property
    def time(self) -> float:
        """Simulated time s: ``steps * dt``."""
        return self.steps * self.dt

    # ------------------------------------------------------------------ sensing
    @property
    def n_humans(self) -> int:
        return len(self.human_positions)

    def visible_mask(self) -> np.ndarray:
        """``(N,)`` bool: humans whose centre is within ``sensing_range`` of the robot's centre."""
        return within_range(self.human_positions, self.robot_position, self.scenario.robot.sensing_range)

    def observe(self) -> Observation:
        """What the robot senses now (humans beyond the sensing range are removed; the arena is the
        known map unless the scenario is open space, ``walls: false``)."""
        r = self.scenario.robot
        vis = np.flatnonzero(self.visible_mask())
        # fancy indexing copies: the planner's arrays are its own
        humans = HumanArrays(self.human_positions[vis], self.human_velocities[vis], self._human_radii[vis], vis)
        robot = RobotState(
            self.robot_position.copy(), self.robot_velocity.copy(), r.radius, r.v_max, self._robot_goal.copy()
        )
        bounds = self.scenario.bounds if self.scenario.walls else None
        return Observation(self.time, robot, humans, self._obstacles, self.dt, r.sensing_range, bounds)

    def clone(self) -> CrowdSim:
        """An independent copy of the whole state (arrays and random streams): stepping it never
        changes this simulator, and both draw the same random numbers from here on. Social-force
        crowds only (the ORCA crowd lives in an RVO2 object that cannot be copied): a
        :class:`SimulationError` otherwise. Used for rollout risk labels (``lrmpc collect``)."""
        if self._orca is not None:
            raise SimulationError("clone() needs a social-force crowd; the ORCA (RVO2) crowd state cannot be copied")
        return copy.deepcopy(self)

    def __getstate__(self) -> dict:
        """Copies and pickles leave out the compiled step's world and state block (views of which the
        state attributes are): the copy rebuilds them from its own attributes at its first step."""
        state = self.__dict__.copy()
        moving = {"_" + name: getattr(self, name) for name in _MOVING}
        state.update(moving, _world=None, _block=None, _kernel=None, _slot=0, _slots=0, _result=None)
        return state

    def true_future(self, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """PRIVILEGED (the oracle bound only; the episode runner calls it, planners never do): the
        humans' positions ``(N, steps + 1, 2)`` at ``time + s dt``, ``s = 0..steps``, and
        ``present`` ``(N, steps + 1)``. Replay: the recording (NaN where absent). Social force: a
        :meth:`clone` stepped ahead with the robot moving on at its current velocity (exact for
        unaware humans). ORCA: :class:`SimulationError` (the RVO2 state cannot be copied)."""
        if self._replay is not None:
            return self._replay.future(self.steps, steps)
        if self._orca is not None:
            raise SimulationError(
                "the humans' true future needs a social-force or replay crowd (ORCA cannot be copied)"
            )
        twin = self.clone()
        out = [twin.human_positions.copy()]
        for _ in range(int(steps)):
            q, v = twin._human_step()
            twin.robot_position = integrate_single_integrator(twin.robot_position, twin.robot_velocity, twin.dt)
            twin.human_positions, twin.human_velocities = q, v
            gap = twin.human_goals - q  # the goal redraws of step() (same test as step_contacts)
            twin._redraw_goals(np.flatnonzero(gap[:, 0] * gap[:, 0] + gap[:, 1] * gap[:, 1] < twin._human_tol2))
            out.append(q.copy())
        pos = np.stack(out, axis=1)
        return pos, np.ones(pos.shape[:2], bool)

    # ------------------------------------------------------------------ dynamics
    def _human_step(self) -> tuple[np.ndarray, np.ndarray]:
        s, c = self.scenario, self.scenario.crowd
        if self._replay is not None:
            return self._replay.step(
                self.steps,
                self.human_positions,
                self.human_velocities,
                self.robot_position,
                s.robot.radius,
                c.social_force,
            )
        if self._orca is not None:
            to_goal = self.human_goals - self.human_positions
            dist = np.linalg.norm(to_goal, axis=1, keepdims=True)
            arrive = self.dt if c.orca.arrival_time is None else c.orca.arrival_time
            pref = to_goal / np.maximum(dist, 1e-9) * np.minimum(self.human_v_pref[:, None], dist / arrive)
            return self._orca.step(
                self.human_positions,
                self.human_velocities,
                pref,
                self._noise_rng,
                self.robot_position,
                self.robot_velocity,
            )
        sf = c.social_force
        if c.aware:
            src_pos, src_radii = self.robot_position[None], self._robot_radius_row
        else:
            src_pos, src_radii = self._no_sources
        return social_force_step(
            self.human_positions,
            self.human_velocities,
            self.human_radii,
            self.human_goals,
            self.human_v_pref,
            c.v_max,
            self.dt,
            sf.tau,
            sf.A,
            sf.B,
            sf.lam,
            sf.A_obs,
            sf.B_obs,
            sf.A_wall,
            sf.B_wall,
            sf.cutoff,
            src_pos,
            src_radii,
            self.obstacles.centers,
            self.obstacles.radii,
            s.arena_size[0] / 2,
            s.arena_size[1] / 2,
            s.walls,
        )

    def _redraw_goals(self, reached: np.ndarray) -> None:
        """New uniform goals for the humans ``reached`` (indices) that came within the goal tolerance
        (none with ``crowd.at_goal: stay``: they keep their goals)."""
        if len(reached) and self.scenario.crowd.at_goal == "redraw":
            with self._layout_errors():
                self.human_goals[reached] = uniform_points(
                    self._goal_uniforms,
                    len(reached),
                    self.scenario,
                    self._no_sources[0],
                    0.0,
                    0.0,
                    "goal",
                    self._geometry,
                )

    def _goal_uniforms(self, shape: tuple[int, int]) -> np.ndarray:
        """The next ``shape = (C, 2)`` uniform draws of the goal-redraw stream: first what is left of the
        pool the compiled step draws from, then the generator's next ones; an emptied pool is filled
        again with the draws that follow, so the stream is the generator's, in order."""
        counters, pool = self._counters, self._pool
        cursor, fill = int(counters[POOL_CURSOR]), int(counters[POOL_FILL])
        take = min(shape[0], fill - cursor)
        u = np.empty(shape)
        u[:take] = pool[cursor : cursor + take]
        counters[POOL_CURSOR] = cursor + take
        if take < shape[0]:
            u[take:] = self._goal_rng.random((shape[0] - take, 2))
            self._top_up_pool()
        return u

    def _top_up_pool(self) -> None:
        """Fill the goal pool: what is left of it moved to its front, then the goal generator's next draws."""
        counters, pool = self._counters, self._pool
        cursor, fill = int(counters[POOL_CURSOR]), int(counters[POOL_FILL])
        pool[: fill - cursor] = pool[cursor:fill]
        self._goal_rng.random(out=pool[fill - cursor :])
        counters[POOL_CURSOR], counters[POOL_FILL] = 0, len(pool)

    def _rebuild(self) -> None:
        """The compiled step's world vector from the state attributes (which then view it, except the
        moving state, copied into a new block), after construction, a copy or an assignment."""
        q = np.asarray(self.human_positions, float)
        n = len(q)
        for name, value, shape in (
            ("human_positions", q, (n, 2)),
            ("human_velocities", self.human_velocities, (n, 2)),
            ("human_goals", self._human_goals, (n, 2)),
            ("human_radii", self._human_radii, (n,)),
            ("human_v_pref", self._human_v_pref, (n,)),
            ("robot_position", self.robot_position, (2,)),
            ("robot_velocity", self.robot_velocity, (2,)),
            ("robot_goal", self._robot_goal, (2,)),
        ):
            if np.shape(value) != shape:
                raise ValueError(f"CrowdSim.{name} must have shape {shape} for {n} humans, got {np.shape(value)}")
        o, g = self._obstacles, self._geometry
        parts = (self._robot_goal, self._human_radii, self._human_v_pref, self._human_goals, o.centers, o.radii)
        world = crowd_world(self._header, *parts, g[2], g[3], self._counters, self._pool)
        robot_goal, radii, v_pref, goals, *_, counters, reached, _, pool = world_parts(world, n)
        self._robot_goal, self._human_radii, self._human_v_pref, self._human_goals = robot_goal, radii, v_pref, goals
        self._counters, self._reached, self._pool, self._world = counters, reached, pool, world
        self._kernel = compiled_crowd_step()  # the buffers are the types it is compiled for
        self._rows = (slice(0, n), slice(n, 2 * n), 2 * n, 2 * n + 1)  # a slot's parts (see _state_property)
        w, p, u = np.asarray(self.human_velocities, float), self.robot_position, self.robot_velocity
        self._next_block(np.concatenate([q, w, [p, u]]))

    def _prepare(self) -> int:
        """Before a step that cannot write the next slot of the current block: the buffers rebuilt from
        the attributes after an assignment; at the end of the block, its first slot again if no view of
        the block is left (the step reads the last slot), else a new block. Returns the slot to write."""
        if self._world is None:
            self._rebuild()
            return 1
        self._clear_views()  # as the step leaves them
        if _refcount(self._block) == 2:  # no view holds it
            return 0
        self._next_block(self._block[-1])
        return 1

    def _clear_views(self) -> None:
        """Forget the views of the current slot (the moving state): the next read makes them again."""
        self._human_positions = self._human_velocities = self._robot_position = self._robot_velocity = None

    def _next_block(self, state: np.ndarray) -> None:
        """A new block of state slots with ``state`` ``(2 N + 2, 2)`` (positions, velocities, the robot's
        position and velocity) in its slot 0."""
        block = np.empty((_BLOCK_SLOTS, *state.shape))
        block[0] = state
        self._block, self._slot, self._slots = block, 1, _BLOCK_SLOTS

    def step(self, velocity) -> StepResult:
        """Advance robot and crowd by ``dt`` with the commanded robot velocity ``(2,)`` m/s.

        The command is clipped to ``||v|| <= v_max``. Collisions are checked with a swept test over
        the whole step (robot vs each human with both moving linearly, robot vs each obstacle);
        a collision wins over reaching the goal in the same step.
        """
        if self.outcome is not None:
            raise SimulationError(f"episode already ended ({self.outcome}); create a new CrowdSim")
        v = velocity if type(velocity) is _ndarray else _asarray(velocity, _FLOAT)
        try:  # any other shape or element type fails to unpack or to give numbers
            vx, vy = v.tolist()
            speed = _hypot(vx, vy)
        except (TypeError, ValueError):
            raise ValueError(f"robot action must be a velocity (2,) of numbers, got {v.dtype} {v.shape}") from None
        if not speed <= self._robot_v_max:  # beyond the limit, or not a number
            if not (math.isfinite(vx) and math.isfinite(vy)):
                raise ValueError(f"robot action must be finite, got {v.tolist()}")
            vx, vy = (_asarray(v, _FLOAT) * (self._robot_v_max / speed)).tolist()
        k = self._slot
        if k >= self._slots:  # the block is full, or a state attribute was assigned
            k = self._prepare()
        if self._moved_by_model:  # replay or ORCA: the crowd model moves the humans, the kernel checks contacts
            n = len(self.human_positions)
            self._block[k, :n], self._block[k, n : 2 * n] = self._human_step()
        min_h = self._kernel(self._block, k, vx, vy, self._world)
        # slot k's views (the moving state) are made when read: _clear_views, inline
        self._human_positions = self._human_velocities = self._robot_position = self._robot_velocity = None
        self._slot = k + 1
        self.steps = steps = self.steps + 1
        if min_h < 0.0:  # -status (crowd_step), the distance in the counters
            min_h = self._settle(int(-min_h))
        elif steps >= self._max_steps:
            self.outcome = "timeout"
        if _refcount(self._result) > 2:  # the caller still holds the last result (or there is none yet)
            self._result = _new_object(StepResult)  # StepResult(...) without its __init__
            self._result.outcome = self._result.collision_kind = None
        result = self._result  # else the last one: of a step after which the episode went on
        result.min_human_distance = min_h
        if self.outcome is not None:  # the episode's last step
            result.outcome, result.collision_kind = self.outcome, self.collision_kind
        return result

    def _settle(self, status: int) -> float:
        """What a step's ``status`` bits (:func:`crowd_step`) mean: goals left to redraw here, a goal pool to
        top up, the outcome. Returns the step's smallest robot-human distance m (from the counters)."""
        if status & REDRAW_LEFT:
            self._redraw_goals(self._reached[: int(self._counters[N_REACHED])].astype(np.int64))
        elif status & POOL_LOW:
            self._top_up_pool()
        if status & (HIT_HUMAN | HIT_OBSTACLE):
            self.outcome, self.collision_kind = "collision", "human" if status & HIT_HUMAN else "obstacle"
        elif status & REACHED:
            self.outcome = "success"
        elif self.steps >= self._max_steps:
            self.outcome = "timeout"
        return float(self._counters[MIN_H])
