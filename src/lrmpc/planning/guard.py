"""A guard around any :class:`~lrmpc.planning.base.Planner`: a decision always comes back, finite, and says
when it was not the planner's normal one.

:class:`GuardedPlanner` (``guard(planner)``) wraps ``act`` so that, per decision:

- an observation holding a NaN or an infinite value (a sensor glitch) **never reaches the planner**:
  the guard returns the safe command instead (reason ``"nonfinite_observation"``);
- an exception raised inside ``act`` (a solver exception, a bug) becomes the safe command (reason
  ``"planner_error"``, the error text kept); the planner's state is not reset, so a planner with a
  warm start should make sure a failed solve leaves it usable;
- a returned velocity that is not a finite ``(2,)`` vector becomes the safe command (reason
  ``"invalid_action"``);
- with a time budget (``decision_budget_ms``), a decision that took longer is flagged
  (``over_budget``, counted). With ``on_overrun="flag"`` (the default) the planner's late answer is
  still used, so results do not depend on the machine's speed; ``on_overrun="fallback"`` replaces it
  with the safe command as a real-time loop would (reason ``"over_budget"``; wall-time dependent).

The **safe command** is the planner's own ``safe_action(obs)`` when it defines one (e.g. the shifted
previous MPC plan; it may return an :class:`Action` or a velocity), else braking: zero velocity (the
robot is a single integrator, so it stops at once). If ``safe_action`` itself raises or returns
something non-finite, the guard brakes. Every safe command is an ``Action`` with ``fallback=True``
and an explanation holding ``"fallback_reason"`` and, where there is one, ``"error"``, whether or not
``explain`` was asked. A planner's own fallbacks (its ``Action.fallback``) pass through unchanged.

**The time budget is measured here but must be honoured by the planner**: the guard cannot stop a
decision that runs long (Python offers no safe way to interrupt a solver), it can only notice
afterwards. A planner that can stop early (an MPC iteration cap or solver time limit, an anytime
global planner) should define ``set_decision_budget(budget_s: float | None)``; the guard calls it
once with the budget in seconds (``None``: no budget), and the planner then returns its best answer,
or its own flagged fallback, within that time.

Counters (:attr:`GuardedPlanner.counts`, reset by ``reset``): ``decisions``, ``fallbacks`` (all steps
with ``fallback=True``), ``planner_fallbacks`` (the planner's own), ``nonfinite_observation``,
``planner_error``, ``invalid_action``, ``over_budget``, ``safe_action_failed``; ``last_error`` is the
most recent error text, ``first_error`` the first exception text caught in ``act``.

Where the benchmark applies it: :func:`lrmpc.eval.episode.run_episode` wraps every planner it is given
(``guard=True`` by default), so planners made by :func:`lrmpc.planning.registry.make_planner` stay
the plain objects; a library user driving a robot wraps once: ``planner = guard(make_planner("orca"))``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from lrmpc.planning.base import Action
from lrmpc.sim.types import Observation

OVERRUN_POLICIES = ("flag", "fallback")
REASONS = ("nonfinite_observation", "planner_error", "invalid_action", "over_budget")
_COUNTERS = (
    "decisions",
    "fallbacks",
    "planner_fallbacks",
    "nonfinite_observation",
    "planner_error",
    "invalid_action",
    "over_budget",
    "safe_action_failed",
)


def nonfinite_field(obs: Observation) -> str | None:
    """The name of the first field of ``obs`` holding a NaN or inf (``"humans.positions"``, ...), or None."""
    checks = (
        ("time", obs.time),
        ("dt", obs.dt),
        ("robot.position", obs.robot.position),
        ("robot.velocity", obs.robot.velocity),
        ("robot.goal", obs.robot.goal),
        ("robot.radius", obs.robot.radius),
        ("robot.v_max", obs.robot.v_max),
        ("humans.positions", obs.humans.positions),
        ("humans.velocities", obs.humans.velocities),
        ("humans.radii", obs.humans.radii),
        ("obstacles.centers", obs.obstacles.centers),
        ("obstacles.radii", obs.obstacles.radii),
    )
    for name, value in checks:
        try:
            ok = bool(np.all(np.isfinite(np.asarray(value, dtype=float))))
        except (TypeError, ValueError):
            ok = False
        if not ok:
            return name
    return None


def _as_velocity(value) -> np.ndarray | None:
    """``value`` (an Action's velocity) as a finite float ``(2,)`` array, or None."""
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None
    if v.shape != (2,) or not np.all(np.isfinite(v)):
        return None
    return v


def brake(obs: Observation | None = None) -> np.ndarray:
    """The last-resort safe command: zero velocity."""
    return np.zeros(2)


class GuardedPlanner:
    """``planner`` behind the guard (module docstring). Other attributes are forwarded to ``planner``.

    ``decision_budget_ms``: per-decision wall-time budget (None: no budget); ``on_overrun``: ``"flag"``
    or ``"fallback"``; ``clock``: seconds as a float (``time.perf_counter``; injectable for tests).
    """

    def __init__(
        self,
        planner,
        *,
        decision_budget_ms: float | None = None,
        on_overrun: str = "flag",
        clock: Callable[[], float] = time.perf_counter,
    ):
        if isinstance(planner, GuardedPlanner):
            planner = planner.inner
        if decision_budget_ms is not None:
            if isinstance(decision_budget_ms, bool) or not isinstance(decision_budget_ms, (int, float)):
                raise ValueError(f"--decision-budget-ms must be a number, got {decision_budget_ms!r}")
            if not (decision_budget_ms > 0 and np.isfinite(decision_budget_ms)):
                raise ValueError(f"--decision-budget-ms must be positive, got {decision_budget_ms!r}")
        if on_overrun not in OVERRUN_POLICIES:
            raise ValueError(f"on_overrun must be one of {', '.join(OVERRUN_POLICIES)}, got {on_overrun!r}")
        self.inner = planner
        self.decision_budget_ms = None if decision_budget_ms is None else float(decision_budget_ms)
        self.on_overrun = on_overrun
        self._clock = clock
        hook = getattr(planner, "set_decision_budget", None)
        if callable(hook):
            hook(None if self.decision_budget_ms is None else self.decision_budget_ms / 1e3)
        self.counts: dict[str, int] = dict.fromkeys(_COUNTERS, 0)
        self.last_error: str | None = None
        self.first_error: str | None = None

    @property
    def name(self) -> str:
        return getattr(self.inner, "name", type(self.inner).__name__)

    def __getattr__(self, item: str) -> Any:
        if item == "inner":  # not set yet (during unpickling): avoid infinite recursion
            raise AttributeError(item)
        return getattr(self.inner, item)

    def reset(self, *, seed: int | None = None) -> None:
        self.counts = dict.fromkeys(_COUNTERS, 0)
        self.last_error = self.first_error = None
        self.inner.reset(seed=seed)

    def safe_action(self, obs: Observation, reason: str, error: str | None = None) -> Action:
        """The safe command for ``obs`` (the planner's ``safe_action`` if it has one, else braking)."""
        velocity, explanation = None, {}
        own = getattr(self.inner, "safe_action", None)
        if callable(own):
            try:
                out = own(obs)
                if isinstance(out, Action):
                    velocity, explanation = _as_velocity(out.velocity), dict(out.explanation)
                else:
                    velocity = _as_velocity(out)
            except Exception as exc:  # noqa: BLE001 (the guard's whole point)
                error = f"{error}; " if error else ""
                error += f"safe_action failed: {type(exc).__name__}: {exc}"
            if velocity is None:
                self.counts["safe_action_failed"] += 1
        safe = "planner" if velocity is not None else "brake"
        if velocity is None:
            velocity = brake(obs)
        explanation.update(fallback_reason=reason, safe_command=safe)
        if error is not None:
            explanation["error"] = error
            self.last_error = error
            if reason == "planner_error" and self.first_error is None:
                self.first_error = error
        self.counts[reason] += 1
        return Action(velocity=velocity, fallback=True, explanation=explanation)

    def act(self, obs: Observation, *, explain: bool = False) -> Action:
        self.counts["decisions"] += 1
        action = self._act(obs, explain)
        if action.fallback:
            self.counts["fallbacks"] += 1
        return action

    def _act(self, obs: Observation, explain: bool) -> Action:
        bad = nonfinite_field(obs)
        if bad is not None:
            return self.safe_action(obs, "nonfinite_observation", f"non-finite value in observation {bad}")
        t0 = self._clock()
        try:
            action = self.inner.act(obs, explain=explain)
        except Exception as exc:  # noqa: BLE001 (the guard's whole point)
            return self.safe_action(obs, "planner_error", f"{type(exc).__name__}: {exc}")
        elapsed_ms = (self._clock() - t0) * 1e3
        velocity = _as_velocity(getattr(action, "velocity", None))
        if velocity is None:
            shown = getattr(action, "velocity", action)
            return self.safe_action(obs, "invalid_action", f"planner returned an invalid velocity {shown!r}")
        over = self.decision_budget_ms is not None and elapsed_ms > self.decision_budget_ms
        if over and self.on_overrun == "fallback":
            return self.safe_action(
                obs, "over_budget", f"decision took {elapsed_ms:.1f} ms, over the {self.decision_budget_ms:g} ms budget"
            )
        if over:
            self.counts["over_budget"] += 1
        if bool(action.fallback):
            self.counts["planner_fallbacks"] += 1
        if over:
            explanation = {**action.explanation, "over_budget": True, "decision_ms": elapsed_ms}
            return Action(velocity=velocity, fallback=bool(action.fallback), explanation=explanation)
        if velocity is not action.velocity:
            return Action(velocity=velocity, fallback=bool(action.fallback), explanation=action.explanation)
        return action


def guard(planner, **options) -> GuardedPlanner:
    """``planner`` wrapped in a :class:`GuardedPlanner` (an already guarded one is re-wrapped with ``options``)."""
    return GuardedPlanner(planner, **options)


__all__ = ["OVERRUN_POLICIES", "REASONS", "GuardedPlanner", "brake", "guard", "nonfinite_field"]
