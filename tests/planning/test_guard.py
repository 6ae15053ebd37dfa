"""The planner guard: bad input never reaches a planner, planner faults become counted safe fallbacks."""

from __future__ import annotations

import numpy as np
import pytest

from lrmpc.eval.episode import run_episode
from lrmpc.planning.base import Action
from lrmpc.planning.guard import GuardedPlanner, guard, nonfinite_field
from lrmpc.planning.registry import make_planner
from lrmpc.sim.scenario import load_scenario
from lrmpc.sim.types import HumanArrays, Observation, RobotState, StaticObstacles


def make_obs(*, human=(2.0, 0.0), robot=(0.0, 0.0), human_vel=(0.0, 0.0)) -> Observation:
    r = RobotState(np.array(robot, float), np.zeros(2), 0.3, 1.0, np.array([5.0, 0.0]))
    h = HumanArrays(np.array([human], float), np.array([human_vel], float), np.array([0.3]), np.array([0]))
    return Observation(0.0, r, h, StaticObstacles(), 0.25, 5.0)


class Spy:
    """Records the observations it gets; returns ``velocity`` (as given, unchecked) or raises ``error``."""

    name = "spy"

    def __init__(self, velocity=(0.5, 0.0), error=None, fallback=False):
        self.velocity, self.error, self.fallback = velocity, error, fallback
        self.seen, self.resets = [], 0

    def reset(self, *, seed=None):
        self.resets += 1

    def act(self, obs, *, explain=False):
        self.seen.append(obs)
        if self.error is not None:
            raise self.error
        return Action(velocity=self.velocity, fallback=self.fallback, explanation={"note": "spy"} if explain else {})


class WithSafe(Spy):
    def __init__(self, safe, **kw):
        super().__init__(**kw)
        self.safe = safe

    def safe_action(self, obs):
        if isinstance(self.safe, Exception):
            raise self.safe
        return self.safe


@pytest.mark.parametrize(
    ("obs", "field"),
    [
        (make_obs(human=(np.nan, 0.0)), "humans.positions"),
        (make_obs(human_vel=(np.inf, 0.0)), "humans.velocities"),
        (make_obs(robot=(0.0, -np.inf)), "robot.position"),
    ],
)
def test_a_nonfinite_observation_never_reaches_the_planner(obs, field):
    spy = Spy()
    g = guard(spy)
    assert nonfinite_field(obs) == field
    action = g.act(obs)
    assert spy.seen == [] and action.fallback
    assert np.array_equal(action.velocity, [0.0, 0.0])  # braking: no safe_action defined
    assert action.explanation["fallback_reason"] == "nonfinite_observation" and field in action.explanation["error"]
    assert action.explanation["safe_command"] == "brake"
    assert g.counts["nonfinite_observation"] == 1 and g.counts["fallbacks"] == 1 and g.counts["decisions"] == 1
    assert nonfinite_field(make_obs()) is None


def test_the_planners_own_safe_action_is_used():
    obs = make_obs(human=(np.nan, 0.0))
    g = guard(WithSafe(np.array([0.2, 0.1])))
    action = g.act(obs)
    assert np.allclose(action.velocity, [0.2, 0.1]) and action.fallback
    assert action.explanation["safe_command"] == "planner"
    g = guard(WithSafe(Action(velocity=np.array([0.1, 0.0]), explanation={"predicted_trajectory": np.zeros((3, 2))})))
    action = g.act(obs)
    assert np.allclose(action.velocity, [0.1, 0.0]) and "predicted_trajectory" in action.explanation


@pytest.mark.parametrize("safe", [RuntimeError("no previous plan"), np.array([np.nan, 0.0]), "fast", None])
def test_a_failing_safe_action_brakes(safe):
    g = guard(WithSafe(safe))
    action = g.act(make_obs(human=(np.nan, 0.0)))
    assert np.array_equal(action.velocity, [0.0, 0.0]) and action.fallback
    assert g.counts["safe_action_failed"] == 1 and action.explanation["safe_command"] == "brake"
    if isinstance(safe, Exception):
        assert "safe_action failed: RuntimeError: no previous plan" in action.explanation["error"]


def test_an_exception_in_act_is_a_fallback_with_the_error_kept():
    g = guard(Spy(error=ZeroDivisionError("solver blew up")))
    action = g.act(make_obs())
    assert action.fallback and np.array_equal(action.velocity, [0.0, 0.0])
    assert action.explanation["fallback_reason"] == "planner_error"
    assert action.explanation["error"] == "ZeroDivisionError: solver blew up"
    assert g.counts["planner_error"] == 1 and g.first_error == g.last_error == "ZeroDivisionError: solver blew up"


@pytest.mark.parametrize("velocity", [(np.nan, 0.0), (np.inf, 1.0), (1.0, 2.0, 3.0), None, "go"])
def test_an_invalid_velocity_is_a_fallback(velocity):
    g = guard(Spy(velocity=velocity))
    action = g.act(make_obs())
    assert action.fallback and np.array_equal(action.velocity, [0.0, 0.0])
    assert action.explanation["fallback_reason"] == "invalid_action" and g.counts["invalid_action"] == 1


def test_normal_decisions_and_the_planners_own_fallbacks_pass_through():
    spy = Spy(velocity=(0.5, 0.0))
    g = guard(spy)
    action = g.act(make_obs(), explain=True)
    assert not action.fallback and np.allclose(action.velocity, [0.5, 0.0]) and action.explanation == {"note": "spy"}
    assert len(spy.seen) == 1 and g.counts["fallbacks"] == 0
    g = guard(Spy(fallback=True))
    assert g.act(make_obs()).fallback
    assert g.counts["planner_fallbacks"] == 1 and g.counts["fallbacks"] == 1


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


class Slow(Spy):
    """Advances a fake clock by ``ms`` per decision (no real waiting); records its budget hook."""

    def __init__(self, clock, ms):
        super().__init__()
        self.clock, self.ms, self.budget_s = clock, ms, "unset"

    def set_decision_budget(self, budget_s):
        self.budget_s = budget_s

    def act(self, obs, *, explain=False):
        self.clock.t += self.ms / 1e3
        return super().act(obs, explain=explain)


def test_decisions_over_budget_are_flagged_and_the_planner_gets_the_budget():
    clock = FakeClock()
    slow = Slow(clock, ms=50.0)
    g = GuardedPlanner(slow, decision_budget_ms=20.0, clock=clock)
    assert slow.budget_s == pytest.approx(0.02)
    action = g.act(make_obs())
    assert not action.fallback and np.allclose(action.velocity, [0.5, 0.0])  # "flag": the late answer is kept
    assert action.explanation["over_budget"] and action.explanation["decision_ms"] == pytest.approx(50.0)
    assert g.counts["over_budget"] == 1
    slow.ms = 5.0
    assert "over_budget" not in g.act(make_obs()).explanation and g.counts["over_budget"] == 1
    GuardedPlanner(slow, clock=clock)
    assert slow.budget_s is None


def test_over_budget_can_fall_back():
    clock = FakeClock()
    g = GuardedPlanner(Slow(clock, ms=50.0), decision_budget_ms=20.0, on_overrun="fallback", clock=clock)
    action = g.act(make_obs())
    assert action.fallback and action.explanation["fallback_reason"] == "over_budget"
    assert "over the 20 ms budget" in action.explanation["error"] and g.counts["over_budget"] == 1


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"decision_budget_ms": 0}, "positive"),
        ({"decision_budget_ms": -5.0}, "positive"),
        ({"decision_budget_ms": float("nan")}, "positive"),
        ({"decision_budget_ms": "10"}, "number"),
        ({"on_overrun": "ignore"}, "on_overrun"),
    ],
)
def test_bad_guard_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        GuardedPlanner(Spy(), **kwargs)


def test_forwarding_reset_and_rewrapping():
    orca = make_planner("orca")
    g = guard(orca)
    assert g.name == "orca" and g.config is orca.config and g.inner is orca
    assert guard(g).inner is orca  # never a guard around a guard
    spy = Spy(error=RuntimeError("x"))
    g = guard(spy)
    g.act(make_obs())
    g.reset(seed=1)
    assert spy.resets == 1 and g.counts["decisions"] == 0 and g.first_error is None


@pytest.mark.parametrize("method", ["orca", "sf"])
def test_registry_planners_survive_nan_observations(method):
    g = guard(make_planner(method))
    g.reset(seed=0)
    for obs in (make_obs(human=(np.nan, 1.0)), make_obs(human_vel=(0.0, np.inf)), make_obs()):
        action = g.act(obs)
        assert np.all(np.isfinite(action.velocity)) and action.velocity.shape == (2,)
    assert g.counts["nonfinite_observation"] == 2 and g.counts["fallbacks"] == 2


def test_an_episode_goes_on_after_planner_faults_and_unguarded_runs_raise():
    scenario = load_scenario("free-aware").replace(time_limit=5.0)

    class Flaky(Spy):
        def act(self, obs, *, explain=False):
            self.seen.append(obs)
            if len(self.seen) % 3 == 0:
                raise RuntimeError("every third decision fails")
            return Action(velocity=np.array([0.5, 0.0]))

    trace = run_episode(Flaky(), scenario, seed=0, episode=0)
    assert trace.n_steps > 3 and trace.guard_counts["planner_error"] == trace.n_steps // 3
    assert int(trace.fallbacks.sum()) == trace.n_steps // 3
    assert trace.planner_error == "RuntimeError: every third decision fails"
    assert [r for r in trace.fallback_reasons if r] == ["planner_error"] * (trace.n_steps // 3)
    with pytest.raises(RuntimeError, match="every third"):
        run_episode(Flaky(), scenario, seed=0, episode=0, guard=False)
    with pytest.raises(ValueError, match="guard"):
        run_episode(Flaky(), scenario, guard=False, decision_budget_ms=10.0)
