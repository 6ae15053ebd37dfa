"""Gymnasium environment ``lrmpc/CrowdNav-v0``: a thin shell over :class:`~lrmpc.sim.simulator.CrowdSim`.

Registration
------------
``import lrmpc`` registers the id (:mod:`lrmpc.gym_registration`; Gymnasium 1.x has no plugin entry
points, so there is none to declare), without importing Gymnasium itself until you do::

    import gymnasium as gym
    import lrmpc

    env = gym.make("lrmpc/CrowdNav-v0", scenario="obstacle-aware")  # a name or a YAML/JSON file
    envs = gym.make_vec("lrmpc/CrowdNav-v0", num_envs=4, vectorization_mode="async")
    envs.reset(seed=0)  # sub-env i gets gymnasium seed i

Gymnasium's ``module:id`` syntax works too: ``gym.make("lrmpc.sim.env:lrmpc/CrowdNav-v0")``.

Seeds (gymnasium seed -> CrowdSim ``(seed, episode)``)
------------------------------------------------------
An episode of :class:`CrowdSim` is a pure function of ``(scenario, seed, episode)``. The env maps:

* ``reset(seed=s)``: CrowdSim ``seed = seed_offset + s`` and ``episode = 0``;
* every later ``reset()`` without a seed: same CrowdSim seed, ``episode + 1``;
* a first ``reset()`` without any seed: gymnasium seeds ``np_random`` from OS entropy and the
  CrowdSim seed is ``seed_offset + np_random.integers(2**31)``, ``episode = 0``.

``seed_offset`` defaults to :data:`TRAIN_SEED_OFFSET` (1,000,000). Evaluation (``run_episode``,
``lrmpc demo``) uses CrowdSim seed 0 by default, so with the default offset a training run never
meets an evaluation crowd (vectorised envs seeded ``s, s+1, ...`` get seeds ``offset+s, ...``).
To replay evaluation episodes deliberately, pass ``seed_offset=0`` and ``reset(seed=0)``: the k-th
reset then gives exactly ``CrowdSim(scenario, seed=0, episode=k)``.

With a mixture (``scenarios=[...]``) the scenario of each episode is drawn from a generator seeded
by ``(CrowdSim seed, episode)`` only, so it too is reproducible and independent of the history.

Variants (flattened observations, normalised actions, other rewards) are built with wrappers
(e.g. ``gymnasium.wrappers.FlattenObservation``, ``RescaleAction``) or with :class:`RewardConfig`,
not by subclassing :class:`CrowdNavEnv`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from lrmpc.checks import finite, non_negative
from lrmpc.gym_registration import ENV_ID as ENV_ID  # re-exported: the id lives with the registration
from lrmpc.gym_registration import register_envs
from lrmpc.sim.scenario import ScenarioConfig, load_scenario
from lrmpc.sim.simulator import CrowdSim
from lrmpc.sim.types import Observation

TRAIN_SEED_OFFSET = 1_000_000
DEFAULT_SCENARIO = "obstacle-unaware"
_MIXTURE_TAG = 0x5CE  # extra SeedSequence word: the mixture draw is independent of CrowdSim's own streams

ROBOT_FIELDS = ("goal_dx", "goal_dy", "vx", "vy", "px", "py", "radius", "v_max")
"""Layout of ``obs["robot"]`` (8,): goal minus robot position (m), robot velocity (m/s), robot
position (m, world frame), robot radius (m), robot max speed (m/s)."""


@dataclass(frozen=True)
class RewardConfig:
    """Reward constants (CrowdNav++ style). The reward of a step is the sum of three terms:

    * terminal: ``success_reward`` (+10) on success, ``collision_penalty`` (-20) on a collision,
      ``timeout_reward`` (0) on a timeout, 0 otherwise;
    * discomfort (not on collision steps): with ``d`` the smallest *surface* distance (m) between
      robot and any human during the step (swept, as the collision check),
      ``(d - discomfort_dist) * discomfort_factor * dt`` when ``d < discomfort_dist`` (0.25 m, factor 10);
    * progress shaping: ``potential_factor * (previous goal distance - current goal distance)`` (factor 2),
      goal distances centre to goal point in m.

    Unlike CrowdNav++'s if/elif chain, the shaping is added on every step (including the terminal
    one), so it telescopes to ``2 * (initial - final goal distance)`` over an episode.
    """

    success_reward: float = 10.0
    collision_penalty: float = -20.0
    timeout_reward: float = 0.0
    discomfort_dist: float = 0.25
    discomfort_factor: float = 10.0
    potential_factor: float = 2.0

    def __post_init__(self):
        finite(self, "success_reward", "collision_penalty", "timeout_reward")
        non_negative(self, "discomfort_dist", "discomfort_factor", "potential_factor")


def compute_reward(
    cfg: RewardConfig,
    *,
    outcome: str | None,
    prev_goal_distance: float,
    goal_distance: float,
    human_surface_distance: float,
    dt: float,
) -> tuple[float, dict[str, float]]:
    """Reward of one step and its terms ``{"terminal", "discomfort", "progress"}`` (see :class:`RewardConfig`).

    ``outcome`` is ``None`` while the episode runs, else ``"success"``, ``"collision"`` or ``"timeout"``;
    ``human_surface_distance`` is ``inf`` when there are no humans.
    """
    terminal = {
        None: 0.0,
        "success": cfg.success_reward,
        "collision": cfg.collision_penalty,
        "timeout": cfg.timeout_reward,
    }[outcome]
    discomfort = 0.0
    if outcome != "collision" and human_surface_distance < cfg.discomfort_dist:
        discomfort = (human_surface_distance - cfg.discomfort_dist) * cfg.discomfort_factor * dt
    progress = cfg.potential_factor * (prev_goal_distance - goal_distance)
    terms = {"terminal": float(terminal), "discomfort": float(discomfort), "progress": float(progress)}
    return terms["terminal"] + terms["discomfort"] + terms["progress"], terms


def _resolve_scenario(spec: str | Path | ScenarioConfig) -> ScenarioConfig:
    if isinstance(spec, ScenarioConfig):
        return spec
    if isinstance(spec, (str, Path)):
        return load_scenario(spec)
    raise TypeError(f"a scenario must be a name, a path or a ScenarioConfig, got {type(spec).__name__}")


def _box(bound, shape) -> spaces.Box:
    high = np.broadcast_to(np.asarray(bound, dtype=np.float32), shape)
    return spaces.Box(low=-high, high=high, shape=shape, dtype=np.float32)


def observation_arrays(obs: Observation, max_humans: int, max_obstacles: int) -> dict[str, np.ndarray]:
    """The env's ``Dict`` observation (see :class:`CrowdNavEnv`) built from a planner's :class:`Observation`.

    The env itself uses this function, so a learned planner that calls it on ``sim.observe()`` gets
    exactly the arrays the policy was trained on: the nearest ``max_humans`` sensed humans and the
    nearest-surface ``max_obstacles`` obstacles, zero padded, with 0/1 masks; all float32.
    """
    r, h, o = obs.robot, obs.humans, obs.obstacles
    robot = np.concatenate([r.goal - r.position, r.velocity, r.position, [r.radius, r.v_max]])

    humans = np.zeros((max_humans, 4), np.float32)
    humans_mask = np.zeros(max_humans, np.float32)
    if len(h):
        rel = h.positions - r.position
        keep = np.argsort(np.linalg.norm(rel, axis=1), kind="stable")[:max_humans]
        humans[: len(keep), :2] = rel[keep]
        humans[: len(keep), 2:] = h.velocities[keep] - r.velocity
        humans_mask[: len(keep)] = 1.0

    obstacles = np.zeros((max_obstacles, 3), np.float32)
    obstacles_mask = np.zeros(max_obstacles, np.float32)
    if len(o):
        rel = o.centers - r.position
        keep = np.argsort(np.linalg.norm(rel, axis=1) - o.radii, kind="stable")[:max_obstacles]
        obstacles[: len(keep), :2] = rel[keep]
        obstacles[: len(keep), 2] = o.radii[keep]
        obstacles_mask[: len(keep)] = 1.0
    return {
        "robot": robot.astype(np.float32),
        "humans": humans,
        "humans_mask": humans_mask,
        "obstacles": obstacles,
        "obstacles_mask": obstacles_mask,
    }


class CrowdNavEnv(gymnasium.Env):
    """Robot navigation through a crowd (``lrmpc/CrowdNav-v0``).

    Args:
        scenario: a built-in name (``"obstacle-unaware"`` by default), a YAML/JSON path or a
            :class:`ScenarioConfig`.
        scenarios: instead of ``scenario``, a list of them; one is drawn uniformly per episode
            (e.g. ``lrmpc.sim.SCENARIO_NAMES`` for the paper's four). Spaces cover all of them.
        max_humans: rows of ``obs["humans"]`` (default 30); the nearest sensed humans are kept.
        max_obstacles: rows of ``obs["obstacles"]``; default: the most any scenario has (at least 1).
        reward: the :class:`RewardConfig`.
        seed_offset: added to gymnasium's seed to get CrowdSim's seed (module docstring); default
            :data:`TRAIN_SEED_OFFSET` so that training never uses the evaluation seed 0.
        render_mode: ``None`` or ``"rgb_array"``: a matplotlib drawing ``(H, W, 3)`` uint8 with 400 px on
            its long side and the arena's aspect ratio (the largest arena of ``scenarios``).

    Action: ``Box(-v_max, v_max, (2,))`` float32, the commanded velocity ``(vx, vy)`` m/s in the world
    frame; the simulator scales it down to ``||v|| <= v_max``. Non-finite actions raise ``ValueError``.

    Observation (``Dict``, all float32, world-frame axes, metres and m/s):

    * ``robot`` (8,): see :data:`ROBOT_FIELDS`;
    * ``humans`` (max_humans, 4): ``(dx, dy, dvx, dvy)`` human minus robot position and velocity,
      sensed humans only (centre within the sensing range), nearest first, zero padded;
    * ``humans_mask`` (max_humans,): 1 for real rows, 0 for padding;
    * ``obstacles`` (max_obstacles, 3): ``(dx, dy, radius)`` centre minus robot position, nearest
      surface first, zero padded; ``obstacles_mask`` (max_obstacles,) likewise.

    Episode end: ``terminated`` on success or collision, ``truncated`` on the scenario's time limit.
    ``info``: ``outcome`` (None while running), ``collision_kind`` (``"human"``/``"obstacle"``/None),
    ``time`` s, ``is_success``, ``scenario``, ``sim_seed``/``sim_episode`` (CrowdSim's ``seed`` and
    ``episode``; not ``episode``, which SB3's ``Monitor`` and Gymnasium's ``RecordEpisodeStatistics`` own), ``n_sensed``,
    ``min_human_surface_distance`` (swept over the step, inf without humans) and ``reward_terms``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        scenario: str | Path | ScenarioConfig | None = None,
        *,
        scenarios: Sequence[str | Path | ScenarioConfig] | None = None,
        max_humans: int = 30,
        max_obstacles: int | None = None,
        reward: RewardConfig | None = None,
        seed_offset: int = TRAIN_SEED_OFFSET,
        render_mode: str | None = None,
    ):
        if scenario is not None and scenarios is not None:
            raise ValueError("give either scenario or scenarios, not both")
        if scenarios is not None:
            if isinstance(scenarios, (str, Path, ScenarioConfig)) or len(scenarios) == 0:
                raise ValueError("scenarios must be a non-empty list of scenario names, paths or ScenarioConfigs")
            self.scenarios = tuple(_resolve_scenario(s) for s in scenarios)
        else:
            self.scenarios = (_resolve_scenario(DEFAULT_SCENARIO if scenario is None else scenario),)
        if isinstance(max_humans, bool) or not isinstance(max_humans, (int, np.integer)) or max_humans < 1:
            raise ValueError(f"max_humans must be a positive integer, got {max_humans!r}")
        most_obstacles = max(len(s.obstacles) for s in self.scenarios)
        if max_obstacles is None:
            max_obstacles = max(1, most_obstacles)
        if isinstance(max_obstacles, bool) or not isinstance(max_obstacles, (int, np.integer)) or max_obstacles < 1:
            raise ValueError(f"max_obstacles must be a positive integer, got {max_obstacles!r}")
        if isinstance(seed_offset, bool) or not isinstance(seed_offset, (int, np.integer)) or seed_offset < 0:
            raise ValueError(f"seed_offset must be an integer >= 0, got {seed_offset!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.max_humans, self.max_obstacles = int(max_humans), int(max_obstacles)
        self.reward_config = RewardConfig() if reward is None else reward
        self.seed_offset = int(seed_offset)
        self.render_mode = render_mode
        dts = {s.dt for s in self.scenarios}
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / min(dts)))}

        self.action_space = _box(max(s.robot.v_max for s in self.scenarios), (2,))
        self.observation_space = self._make_observation_space()

        self.sim: CrowdSim | None = None
        self.scenario: ScenarioConfig = self.scenarios[0]
        self._sim_seed: int | None = None
        self._episode = -1
        self._goal_distance = 0.0
        self._figure = None

    # ------------------------------------------------------------------ spaces
    def _make_observation_space(self) -> spaces.Dict:
        """Bounds that every value provably respects: the robot moves at most ``v_max * dt`` per
        axis and step, so ``|p| <= |start| + v_max * max_steps * dt`` per axis (plus 1 m slack)."""
        sc = self.scenarios
        reach = max(max(abs(c) for c in s.robot.start) + s.robot.v_max * s.max_steps * s.dt for s in sc) + 1.0
        goal = max(max(abs(c) for c in s.robot.goal) for s in sc)
        obstacle_c = max((max(abs(c) for c in o.center) for s in sc for o in s.obstacles), default=0.0)
        obstacle_r = max((o.radius for s in sc for o in s.obstacles), default=1.0)
        v_robot = max(s.robot.v_max for s in sc)
        v_rel = max(s.robot.v_max + s.crowd.v_max for s in sc) * 1.01 + 1e-3  # margin for clipping round-off
        sensing = max(s.robot.sensing_range for s in sc)
        robot_high = np.array(
            [
                goal + reach,
                goal + reach,
                v_robot * 1.01,
                v_robot * 1.01,
                reach,
                reach,
                max(s.robot.radius for s in sc),
                v_robot,
            ],
            dtype=np.float32,
        )
        robot_low = np.concatenate([-robot_high[:6], np.zeros(2, np.float32)])
        mask = {"low": 0.0, "high": 1.0, "dtype": np.float32}
        return spaces.Dict(
            {
                "robot": spaces.Box(robot_low, robot_high, dtype=np.float32),
                "humans": _box([sensing, sensing, v_rel, v_rel], (self.max_humans, 4)),
                "humans_mask": spaces.Box(shape=(self.max_humans,), **mask),
                "obstacles": spaces.Box(
                    low=np.tile(np.array([-(obstacle_c + reach)] * 2 + [0.0], np.float32), (self.max_obstacles, 1)),
                    high=np.tile(
                        np.array([obstacle_c + reach] * 2 + [obstacle_r], np.float32), (self.max_obstacles, 1)
                    ),
                    dtype=np.float32,
                ),
                "obstacles_mask": spaces.Box(shape=(self.max_obstacles,), **mask),
            }
        )

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._sim_seed, self._episode = self.seed_offset + int(seed), 0
        elif self._sim_seed is None:
            self._sim_seed, self._episode = self.seed_offset + int(self.np_random.integers(2**31)), 0
        else:
            self._episode += 1
        self.scenario = self._draw_scenario(self._sim_seed, self._episode)
        self.sim = CrowdSim(self.scenario, seed=self._sim_seed, episode=self._episode)
        self._goal_distance = self._distance_to_goal()
        return self._observation(), self._info(None, math.inf, None)

    def step(self, action):
        if self.sim is None:
            raise RuntimeError("call reset() before step()")
        try:
            velocity = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"CrowdNavEnv action must be a velocity (vx, vy) in m/s, got {action!r}") from exc
        if velocity.shape != (2,):
            raise ValueError(f"CrowdNavEnv action must have shape (2,) (vx, vy), got shape {velocity.shape}")
        if not np.all(np.isfinite(velocity)):
            raise ValueError(f"CrowdNavEnv action must be finite, got {velocity.tolist()}")
        result = self.sim.step(velocity)
        s = self.scenario
        surface = result.min_human_distance - s.robot.radius - s.crowd.radius  # humans all have crowd.radius
        previous, self._goal_distance = self._goal_distance, self._distance_to_goal()
        reward, terms = compute_reward(
            self.reward_config,
            outcome=result.outcome,
            prev_goal_distance=previous,
            goal_distance=self._goal_distance,
            human_surface_distance=surface,
            dt=s.dt,
        )
        terminated = result.outcome in ("success", "collision")
        truncated = result.outcome == "timeout"
        return self._observation(), reward, terminated, truncated, self._info(result.collision_kind, surface, terms)

    def render(self):
        if self.render_mode != "rgb_array" or self.sim is None:
            return None
        return self._draw()

    def close(self):
        self._figure = None

    # ------------------------------------------------------------------ internals
    def _draw_scenario(self, sim_seed: int, episode: int) -> ScenarioConfig:
        if len(self.scenarios) == 1:
            return self.scenarios[0]
        rng = np.random.default_rng(np.random.SeedSequence([sim_seed, episode, _MIXTURE_TAG]))
        return self.scenarios[int(rng.integers(len(self.scenarios)))]

    def _distance_to_goal(self) -> float:
        return float(np.linalg.norm(self.sim.robot_goal - self.sim.robot_position))

    def _observation(self) -> dict[str, np.ndarray]:
        return observation_arrays(self.sim.observe(), self.max_humans, self.max_obstacles)

    def _info(self, collision_kind: str | None, surface: float, terms: dict[str, float] | None) -> dict[str, Any]:
        sim = self.sim
        return {
            "outcome": sim.outcome,
            "collision_kind": collision_kind,
            "time": float(sim.time),
            "is_success": sim.outcome == "success",
            "scenario": self.scenario.name,
            "sim_seed": sim.seed,
            "sim_episode": sim.episode,
            "n_sensed": int(np.count_nonzero(sim.visible_mask())),
            "min_human_surface_distance": float(surface),
            "reward_terms": dict(terms) if terms is not None else {"terminal": 0.0, "discomfort": 0.0, "progress": 0.0},
        }

    def _draw(self) -> np.ndarray:
        """A light top-down drawing: arena, obstacles (grey), sensed humans (blue) and the others
        (light grey), the robot (orange) with its sensing range, and the goal (green star)."""
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.patches import Circle, Rectangle

        if self._figure is None:
            w = max(s.arena_size[0] for s in self.scenarios) + 2.0
            h = max(s.arena_size[1] for s in self.scenarios) + 2.0
            fig = Figure(figsize=(5.0 * min(1.0, w / h), 5.0 * min(1.0, h / w)), dpi=80)
            FigureCanvasAgg(fig)
            self._figure = fig
        fig = self._figure
        fig.clear()
        ax = fig.add_axes((0.01, 0.01, 0.98, 0.90))
        sim, s = self.sim, self.scenario
        w, hgt = s.arena_size
        ax.add_patch(Rectangle((-w / 2, -hgt / 2), w, hgt, fill=False, lw=1.0, ec="black"))
        for c, rad in zip(sim.obstacles.centers, sim.obstacles.radii):
            ax.add_patch(Circle(c, rad, fc="0.5", ec="0.3"))
        visible = sim.visible_mask()
        for p, rad, vis in zip(sim.human_positions, sim.human_radii, visible):
            ax.add_patch(Circle(p, rad, fc="tab:blue" if vis else "0.85", ec="none"))
        ax.add_patch(Circle(sim.robot_position, s.robot.sensing_range, fill=False, ls="--", lw=0.8, ec="tab:orange"))
        ax.add_patch(Circle(sim.robot_position, s.robot.radius, fc="tab:orange", ec="black"))
        ax.plot(*sim.robot_goal, marker="*", ms=12, color="tab:green")
        ax.set_xlim(-w / 2 - 1, w / 2 + 1)
        ax.set_ylim(-hgt / 2 - 1, hgt / 2 + 1)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        fig.suptitle(f"{s.name}  t={sim.time:.2f} s", fontsize=9)
        fig.canvas.draw()
        return np.array(fig.canvas.buffer_rgba())[..., :3].copy()


register_envs()  # also for ``gym.make("lrmpc.sim.env:lrmpc/CrowdNav-v0")`` without ``import lrmpc``
