"""``attn-rnn``: the learned AttnRNN baseline (CrowdNav++ policy, Liu et al. ICRA 2023) as a Planner.

Loads the weights shipped in the package (``lrmpc/models/attn_rnn.pt``, produced by ``lrmpc train-rl``;
the exact command is in ``lrmpc/models/attn_rnn.json``) or a file given as ``weights``. Each decision
builds the network input from the :class:`~lrmpc.sim.types.Observation` with the env's own
:func:`~lrmpc.sim.env.observation_arrays` (so it sees exactly what it was trained on), and takes the
mean action of the Gaussian policy (deterministic). The LSTM state is carried across ``act`` calls and
cleared by ``reset``. torch and sb3-contrib are imported only when the planner is made.

Other worlds (:class:`TrainingFrame`). The policy's input holds the robot's world position and the
goal offset, so it only knows the arena it was trained in (the scenarios named in its weights'
``train_config``). Each episode, the planner shows the policy its world in that arena's frame: one
rotation and translation, fixed at the episode's first decision, takes the episode's goal to the
training goal and its start->goal direction to the training one; the goal offset is capped at the
training arena's diagonal; humans beyond the training sensing range are left out. Commands are
rotated back. In the training scenarios themselves the frame is the identity.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lrmpc.planning.base import Action, ConfiguredPlanner
from lrmpc.sim.types import HumanArrays, Observation, RobotState, StaticObstacles

SHIPPED_WEIGHTS = "attn_rnn.pt"
GUIDES = ("auto", "none", "multi-rrt")


_CACHE: dict[tuple, tuple] = {}


def _load(path: Path):
    """``load_weights(path)``, cached per file version: the benchmark makes a planner per episode, and the
    policy itself is stateless (the LSTM state lives in each planner), so planners can share it."""
    from lrmpc.learning.attn_rnn import load_weights

    st = path.stat()
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size)
    if key not in _CACHE:
        _CACHE.clear()
        _CACHE[key] = load_weights(path)
    return _CACHE[key]


def shipped_weights_path() -> Path:
    """Path of the weights shipped in the package (``lrmpc/models/attn_rnn.pt``)."""
    from importlib.resources import files

    return Path(str(files("lrmpc") / "models" / SHIPPED_WEIGHTS))


@dataclass(frozen=True)
class AttnRNNPlannerConfig:
    """``weights``: a weights file of ``lrmpc train-rl`` (``None``: the shipped ones);
    ``torch_threads``: threads torch may use in this process (1 is fastest for this small network
    and keeps parallel benchmark workers from oversubscribing the cores; 0 leaves torch's setting).

    The policy never learned to go around static obstacles (it collides with them even in its own
    arena with no humans), so in a world with obstacles it is given a guide and a safety filter:

    - ``guide``: ``"none"`` (the policy is given the goal), ``"multi-rrt"`` (the point one sensing
      range along a Multi-RRT path that keeps ``guide_clearance`` m from the static obstacles, as
      HR-MPC's guide) or ``"auto"`` (Multi-RRT when the episode's first observation has static
      obstacles, else the goal);
    - ``safety_filter``: the command is made safe against the static obstacles by the one-step DCBF
      filter of :mod:`lrmpc.planning.safety` (decay ``safety_gamma`` in (0, 1], inflation
      ``safety_margin`` m).

    The paper's baseline is ``guide="none"``, ``safety_filter=False`` (the registry's ``paper_options``,
    which ``lrmpc reproduce`` uses)."""

    weights: str | None = None
    torch_threads: int = 1
    guide: str = "auto"
    guide_clearance: float = 0.5
    safety_filter: bool = True
    safety_gamma: float = 0.5
    safety_margin: float = 0.05

    def __post_init__(self):
        if self.guide not in GUIDES:
            raise ValueError(f"guide must be one of {', '.join(GUIDES)}, got {self.guide!r}")
        if not 0.0 < self.safety_gamma <= 1.0:
            raise ValueError(f"safety_gamma must be in (0, 1], got {self.safety_gamma}")
        if self.safety_margin < 0:
            raise ValueError(f"safety_margin must be >= 0 m, got {self.safety_margin}")


def _subset(h: HumanArrays, keep: np.ndarray) -> HumanArrays:
    return HumanArrays(h.positions[keep], h.velocities[keep], h.radii[keep], h.ids[keep])


class TrainingFrame:
    """A rigid transform of observations into the training arena's frame (module docstring).

    ``start``, ``goal`` ``(2,)``: the training start and goal; ``diagonal`` m: the training arena's
    diagonal (the cap of the goal offset); ``sensing_range`` m: the training sensing range.
    """

    def __init__(self, start, goal, diagonal: float, sensing_range: float):
        self.start, self.goal = np.asarray(start, float), np.asarray(goal, float)
        self.diagonal, self.sensing_range = float(diagonal), float(sensing_range)
        self.R: np.ndarray | None = None
        self.identity = False

    @classmethod
    def from_meta(cls, meta: dict) -> TrainingFrame | None:
        """The frame of the training scenarios named in the weights' metadata, or None when they
        are not known or do not share one start, goal, arena and sensing range."""
        from lrmpc.sim.scenario import ScenarioError, load_scenario

        names = (meta.get("train_config") or {}).get("scenarios") or []
        try:
            scenarios = [load_scenario(n) for n in names]
        except (ScenarioError, OSError):
            return None
        keys = {(s.robot.start, s.robot.goal, s.arena_size, s.robot.sensing_range) for s in scenarios}
        if len(keys) != 1:
            return None
        start, goal, (w, h), sensing = keys.pop()
        return cls(start, goal, float(np.hypot(w, h)), sensing)

    def reset(self) -> None:
        self.R = None

    def _fix(self, obs: Observation) -> None:
        """Fix the transform from this episode's first observation (robot start, goal)."""
        train_dir = self.goal - self.start
        real_dir = obs.robot.goal - obs.robot.position
        a = np.arctan2(train_dir[1], train_dir[0]) - np.arctan2(real_dir[1], real_dir[0])
        if np.linalg.norm(real_dir) < 1e-9:
            a = 0.0
        c, s = np.cos(a), np.sin(a)
        self.R = np.array([[c, -s], [s, c]]) if abs(a) > 1e-12 else np.eye(2)
        self.identity = abs(a) <= 1e-12 and np.allclose(obs.robot.goal, self.goal, rtol=0, atol=1e-12)

    def to_training(self, obs: Observation) -> Observation:
        """The observation as the policy would have seen it in its training arena."""
        if self.R is None:
            self._fix(obs)
        R, r, h = self.R, obs.robot, obs.humans
        offset = R @ (r.goal - r.position)
        d = float(np.linalg.norm(offset))
        keep = np.linalg.norm(h.positions - r.position, axis=1) <= self.sensing_range if len(h) else np.zeros(0, bool)
        if self.identity and d <= self.diagonal:  # the training arena itself: only the sensing range applies
            return obs if keep.all() else dataclasses.replace(obs, humans=_subset(h, keep))
        if d > self.diagonal:
            offset = offset * (self.diagonal / d)
        position = self.goal - offset
        rel = (h.positions[keep] - r.position) @ R.T
        humans = HumanArrays(position + rel, h.velocities[keep] @ R.T, h.radii[keep], h.ids[keep])
        o = obs.obstacles
        centers = position + (o.centers - r.position) @ R.T if len(o) else o.centers
        robot = RobotState(position, R @ r.velocity, r.radius, r.v_max, self.goal.copy())
        return dataclasses.replace(
            obs, robot=robot, humans=humans, obstacles=StaticObstacles(centers, o.radii), bounds=None
        )

    def to_world(self, velocity: np.ndarray) -> np.ndarray:
        """A velocity command of the training frame in the world frame."""
        return self.R.T @ velocity


class AttnRNNPlanner(ConfiguredPlanner):
    """Learned attention + recurrent policy (``attn-rnn``); explanation: the robot-human attention."""

    Config = AttnRNNPlannerConfig
    name = "attn-rnn"

    def __init__(self, config=None):
        super().__init__(config)
        try:
            import torch

            from lrmpc.learning.attn_rnn import initial_state
        except ImportError as exc:
            raise ImportError(f"attn-rnn needs the learn extra (torch, sb3-contrib): {exc}") from exc
        if self.config.torch_threads > 0:
            torch.set_num_threads(self.config.torch_threads)
        path = Path(self.config.weights) if self.config.weights is not None else shipped_weights_path()
        if not path.is_file():
            raise FileNotFoundError(
                f"attn-rnn weights not found at {path}; train them with "
                "`lrmpc train-rl --steps N --out src/lrmpc/models/attn_rnn.pt` or pass weights=PATH"
            )
        self.weights_path = path
        self.policy, self.arch, self.meta = _load(path)
        self._initial_state = initial_state
        self.frame = TrainingFrame.from_meta(self.meta)
        if self.frame is None:
            warnings.warn(
                f"attn-rnn: {path} does not name one training arena; observations are given to it unchanged",
                RuntimeWarning,
                stacklevel=2,
            )
        self.reset()

    def reset(self, *, seed: int | None = None) -> None:
        """Clear the recurrent state (the policy is deterministic, so ``seed`` is not needed)."""
        self._state = self._initial_state(self.policy, 1)
        self._start = True
        if self.frame is not None:
            self.frame.reset()
        self._guide = None  # chosen at the first decision (``guide="auto"`` looks at the obstacles)
        self._guide_seed = seed

    def _make_guide(self, obs: Observation):
        """The episode's guide (config ``guide``), or None when the policy is given the goal."""
        want = self.config.guide
        if want == "auto":
            want = "multi-rrt" if len(obs.obstacles) else "none"
        if want == "none":
            return None
        from lrmpc.planning.risk_mpc import MultiRRTGuide

        guide = MultiRRTGuide(self.config.guide_clearance)
        guide.reset(self._guide_seed)
        return guide

    def act(self, obs: Observation, *, explain: bool = False) -> Action:
        from lrmpc.sim.env import observation_arrays

        if self._start:
            self._guide = self._make_guide(obs)
        if self._guide is not None:
            waypoint, _ = self._guide.waypoint(obs, obs.sensing_range)
            obs = dataclasses.replace(obs, robot=dataclasses.replace(obs.robot, goal=np.asarray(waypoint, float)))
        seen = self.frame.to_training(obs) if self.frame is not None else obs
        arrays = observation_arrays(seen, self.arch.max_humans, self.arch.max_obstacles)
        action, self._state = self.policy.predict(
            arrays, state=self._state, episode_start=np.array([self._start]), deterministic=True
        )
        self._start = False
        velocity = np.asarray(action, dtype=float).reshape(2)
        if self.frame is not None:
            velocity = self.frame.to_world(velocity)
        filtered = False
        if self.config.safety_filter:
            from lrmpc.planning.safety import filter_static

            velocity, filtered = filter_static(velocity, obs, self.config.safety_gamma, self.config.safety_margin)
        explanation = {}
        if explain:
            weights = self.policy.features_extractor.last_attention
            if weights is not None:
                h = seen.humans
                order = np.argsort(np.linalg.norm(h.positions - seen.robot.position, axis=1), kind="stable")
                order = order[: self.arch.max_humans]
                world = {int(i): p for i, p in zip(obs.humans.ids, obs.humans.positions)}
                explanation = {
                    "safety_filtered": filtered,
                    "attention_positions": np.array([world[int(i)] for i in h.ids[order]]).reshape(-1, 2),
                    "attention_weights": weights[0, : len(order)].copy(),
                }
        return Action(velocity=velocity, explanation=explanation)
