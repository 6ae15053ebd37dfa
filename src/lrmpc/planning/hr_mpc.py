"""``hr-mpc``: Heuristic-Risk MPC (paper Sec. III.A + III.E).

Each decision: (1) the *guide* gives a waypoint ``p_g`` (the final goal, or a point on the way to
it inside the sensing range); (2) candidate local waypoints are sampled in the sensing field;
(3) each gets the heuristic risk of Sec. III.A (:mod:`lrmpc.risk.heuristic`); (4) the
minimum-risk candidate is the target of the DCBF-MPC (:mod:`lrmpc.planning.mpc`), whose first
control is the command. Candidate scheme: ``len(ring_radii)`` rings x ``n_angles`` angles around
the robot (odd rings staggered by half a step, one ray aligned with the robot -> ``p_g``
direction), all within the sensing range, plus ``p_g`` itself.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from lrmpc.planning.base import Action, ConfiguredPlanner
from lrmpc.planning.global_.base import lookahead_point
from lrmpc.planning.mpc.config import MPCConfig
from lrmpc.risk.candidates import ring_candidates
from lrmpc.risk.heuristic import HeuristicRiskConfig, heuristic_risk
from lrmpc.sim.types import Observation


# ---------------------------------------------------------------------- guides
@runtime_checkable
class Guide(Protocol):
    """Where the local planner is heading: ``waypoint(obs) -> (p_g (2,), global path (P, 2) or None)``."""

    def reset(self, seed: int | None = None) -> None: ...

    def waypoint(self, obs: Observation) -> tuple[np.ndarray, np.ndarray | None]: ...


class GoalGuide:
    """The final goal, or the point ``lookahead`` m along the straight line to it (inside the sensing range)."""

    def __init__(self, lookahead: float = 5.0):
        self.lookahead = lookahead

    def reset(self, seed: int | None = None) -> None:
        pass

    def waypoint(self, obs: Observation) -> tuple[np.ndarray, np.ndarray | None]:
        path = np.array([obs.robot.position, obs.robot.goal], float)
        return lookahead_point(path, obs.robot.position, self.lookahead), path


GUIDES = ("goal", "multi-rrt")


class MultiRRTGuide:
    """The global waypoint ``lookahead`` m along a re-planned Multi-RRT path (paper Sec. III.C),
    through :class:`~lrmpc.planning.global_.replanning.Replanner` in its seeded synchronous mode.

    The first call of an episode plans from the robot's position in a :class:`World` made of the
    sensed static obstacles, the arena ``bounds`` (the planner cannot sense them: a config value,
    the paper's 20 x 20 m arena by default) and the clearance robot radius + ``clearance_margin``
    (``HRMPCConfig.guide_clearance``).
    """

    def __init__(self, lookahead: float, bounds, clearance_margin: float):
        from lrmpc.planning.global_.replanning import Replanner

        self.lookahead, self.bounds, self.clearance_margin = lookahead, tuple(bounds), clearance_margin
        self._replanner = Replanner()
        self._seed, self._ready = None, False

    def reset(self, seed: int | None = None) -> None:
        self._seed, self._ready = seed, False

    def waypoint(self, obs: Observation) -> tuple[np.ndarray, np.ndarray | None]:
        from lrmpc.planning.global_.base import World

        pos = obs.robot.position
        if not self._ready:
            world = World(self.bounds, obs.obstacles, obs.robot.radius + self.clearance_margin)
            self._replanner.reset(pos, obs.robot.goal, world, seed=self._seed)
            self._ready = True
        else:
            self._replanner.update(pos)
        return self._replanner.waypoint(pos, self.lookahead), self._replanner.path().waypoints


def make_guide(name: str, lookahead: float, bounds, clearance_margin: float) -> Guide:
    """A guide by name: ``"goal"`` (:class:`GoalGuide`) or ``"multi-rrt"`` (:class:`MultiRRTGuide`);
    the arguments are :class:`HRMPCConfig`'s ``guide_*`` and ``arena_bounds`` fields."""
    if name == "goal":
        return GoalGuide(lookahead)
    if name == "multi-rrt":
        return MultiRRTGuide(lookahead, bounds, clearance_margin)
    raise ValueError(f"unknown guide {name!r}; known: {', '.join(GUIDES)}")


# ---------------------------------------------------------------------- config
def _as(cls, value):
    return cls(**value) if isinstance(value, dict) else value


@dataclass(frozen=True)
class HRMPCConfig:
    """HR-MPC: guide, candidate sampling, heuristic risk weights (``risk``) and the MPC (``mpc``).

    ``guide``: ``"goal"`` (default) or ``"multi-rrt"``; ``guide_lookahead`` m: how far along the
    guide path ``p_g`` lies (5 m = the sensing range; the goal itself once closer); ``arena_bounds``
    (xmin, ymin, xmax, ymax) m: the world the Multi-RRT guide plans in (unused by ``"goal"``);
    ``guide_clearance`` m: what the Multi-RRT guide keeps between the robot's disc and the static
    obstacles (added to the robot radius when it inflates them). 0.5 m, chosen on training seed 3
    (100 episodes of each obstacle scenario, ``hr-mpc`` with ``guide=multi-rrt``, ``lrmpc compare``):
    ``obstacle-unaware`` SR 75 % at 0.1 m (the path hugs the obstacle, where the unaware crowd
    squeezes past it too), 84 % at 0.5 m (McNemar p = 0.08 against 0.1 m), 82 % at 1.0 m;
    ``obstacle-aware`` 100 % for all three. ``ring_radii`` m and ``n_angles``: the candidate rings (1-5 m: the sensing field) and angles per
    ring. ``risk`` / ``mpc``: nested configs (plain dicts are accepted, e.g. from the CLI).

    Tuning (training seeds only; the evaluation seed 0 was never used for it), with
    ``benchmarks/hr_mpc_quality.py``, 30 episodes x 4 scenarios per setting, mean SR over the four:

    ====================================  ======  ======
    setting (MPC unless noted)            seed 1  seed 2
    ====================================  ======  ======
    margin 0.05, xi 0.3, N 10 (start)     84.2*   90.0
    margin 0.15                           87.5*   90.0
    margin 0.25                                   88.3
    margin 0.15, xi 0.2                           84.2
    margin 0.15, risk lambda_dist 2               89.2
    xi 0.5                                81.7*
    xi 0.15 (2 obstacle hits, 5% fb)      87.5*
    N 8                                   83.3*
    n_human_slots 15                      85.8*
    ====================================  ======  ======

    (* before the obstacle rows got their own slack; differences of a few points are within the
    noise of 30 episodes.) On seed 3, margin 0.15 gave 88.3 with the default slack weights
    (100 linear / 1000 quadratic) and 84.2 with 1e4 / 1e4, so the defaults stay. Chosen: ``margin = 0.15`` (best or tied on both seeds, and a larger gap
    to humans is the social point of HR-MPC), ``xi = 0.3`` (0.15-0.2 made the robot hesitate and fall
    back more, 0.5 let humans come closer and collided more in the unaware crowds), ``N = 10``
    (N = 8 lost a few points in the unaware scenarios), risk weights as the paper's form with
    ``lambda_dist = 1``, ``lambda_dir = 2`` (doubling ``lambda_dist`` changed nothing measurable).
    The orientation-risk weight ``risk.lambda_ori = 0.3`` (the last change, on seed 1) cut the time
    to goal by a third at no SR cost (see :class:`~lrmpc.risk.HeuristicRiskConfig`).
    (That tuning constrained all humans, 30 slots.) Since then the MPC constrains the 12 humans of
    closest predicted approach and caps fatrop at 100 iterations (the K study of
    ``benchmarks/mpc_slots_study.py``, training seeds 5 and 6: no outcome changed against 30 slots;
    the numbers are in :class:`~lrmpc.planning.mpc.MPCConfig`).
    """

    guide: str = "goal"
    guide_lookahead: float = 5.0
    guide_clearance: float = 0.5
    arena_bounds: tuple[float, float, float, float] = (-10.0, -10.0, 10.0, 10.0)
    ring_radii: tuple[float, ...] = (1.0, 2.0, 3.0, 4.0, 5.0)
    n_angles: int = 16
    risk: HeuristicRiskConfig = field(default_factory=HeuristicRiskConfig)
    mpc: MPCConfig = field(default_factory=MPCConfig)

    def __post_init__(self):
        object.__setattr__(self, "risk", _as(HeuristicRiskConfig, self.risk))
        object.__setattr__(self, "mpc", _as(MPCConfig, self.mpc))
        object.__setattr__(self, "ring_radii", tuple(float(r) for r in self.ring_radii))
        object.__setattr__(self, "arena_bounds", tuple(float(b) for b in self.arena_bounds))
        if self.guide not in GUIDES:
            raise ValueError(f"guide must be one of {GUIDES}, got {self.guide!r}")
        if not self.guide_clearance >= 0:
            raise ValueError(f"guide_clearance must be >= 0 m, got {self.guide_clearance!r}")
        if self.n_angles < 1 or not self.ring_radii:
            raise ValueError("need at least one ring and one angle")


# ---------------------------------------------------------------------- planner
#: share of a per-decision time budget given to the MPC solve (the rest: candidates and risk)
SOLVE_SHARE = 0.8


class HRMPCPlanner(ConfiguredPlanner):
    """Heuristic-Risk MPC (``hr-mpc``)."""

    Config = HRMPCConfig
    name = "hr-mpc"

    def __init__(self, config: HRMPCConfig | None = None):
        super().__init__(config)
        c = self.config
        self.guide = make_guide(c.guide, c.guide_lookahead, c.arena_bounds, c.guide_clearance)
        self._controller = None
        self._solve_limit_s: float | None = None

    def _controller_for(self, dt: float):
        from lrmpc.planning.mpc.controller import DCBFController

        if self._controller is None or abs(self._controller.config.dt - dt) > 1e-12:
            mpc = dataclasses.replace(self.config.mpc, dt=dt, time_limit_s=self._solve_limit_s)
            self._controller = DCBFController(mpc)
        return self._controller

    def set_decision_budget(self, budget_s: float | None) -> None:
        """Honour a per-decision time budget (called by :mod:`lrmpc.planning.guard`): the MPC solve
        gets ``SOLVE_SHARE`` of it as its time limit (IPOPT stops there; fatrop is bounded by its
        iteration cap), the rest is left for sampling and risk. The controller is rebuilt once."""
        limit = None if budget_s is None else SOLVE_SHARE * float(budget_s)
        if limit != self._solve_limit_s:
            self._solve_limit_s, self._controller = limit, None

    def safe_action(self, obs: Observation) -> Action:
        """The safe command when this decision cannot be made normally (e.g. a non-finite
        observation, see :mod:`lrmpc.planning.guard`): the next control of the previous MPC plan
        (shifted by one step; it was DCBF-safe for the humans predicted when it was planned), or
        braking when there is none left."""
        u = None if self._controller is None else self._controller.next_shifted_control()
        return Action(
            np.zeros(2) if u is None else u,
            fallback=True,
            explanation={"safe_action": "shifted" if u is not None else "brake"},
        )

    def reset(self, *, seed: int | None = None) -> None:
        self.guide.reset(seed)
        if self._controller is not None:
            self._controller.reset()

    def candidates(self, obs: Observation, guide_point: np.ndarray) -> np.ndarray:
        """``(C, 2)``: the rings (one ray towards ``guide_point``) and ``guide_point`` itself."""
        pos = obs.robot.position
        d = guide_point - pos
        phase = float(np.arctan2(d[1], d[0])) if np.linalg.norm(d) > 1e-9 else 0.0
        rings = ring_candidates(pos, self.config.ring_radii, self.config.n_angles, phase)
        return np.vstack([rings, guide_point[None]])

    def human_predictions(self, obs: Observation, controller) -> np.ndarray | None:
        """The sensed humans' positions ``(M, N+1, 2)`` the MPC constrains at stages ``0..N``;
        None: the MPC's constant-velocity prediction (HR-MPC). The oracle overrides this."""
        return None

    def act(self, obs: Observation, *, explain: bool = False) -> Action:
        r = obs.robot
        controller = self._controller_for(obs.dt)
        guide_point, guide_path = self.guide.waypoint(obs)
        cands = self.candidates(obs, np.asarray(guide_point, float))
        terms = heuristic_risk(self.config.risk, r.position, r.radius, cands, guide_point, obs.humans, obs.obstacles)
        i = int(np.argmin(terms.total))
        target = cands[i]
        predictions = self.human_predictions(obs, controller)
        res = controller.solve(r.position, target, r.v_max, r.radius, obs.humans, obs.obstacles, predictions)
        expl = {}
        if explain:
            expl = {
                "candidates": cands,
                "risk": terms.total,
                "chosen": target.copy(),
                "predicted_trajectory": res.trajectory,
                "guide_waypoint": np.asarray(guide_point, float),
                "risk_terms": {
                    "path": terms.path,
                    "orientation": terms.orientation,
                    "goal": terms.goal,
                    "direction": terms.direction,
                    "collision": terms.collision,
                },
                "mpc_status": res.status,
                "mpc_fallback": res.fallback,
                "mpc_solve_ms": res.solve_ms,
                "mpc_slack": res.slack,
            }
            if guide_path is not None:
                expl["global_path"] = guide_path
        return Action(np.asarray(res.velocity, float), fallback=res.fallback is not None, explanation=expl)
