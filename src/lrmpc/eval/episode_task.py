"""One benchmark episode as a worker task (in a worker process or in-process): the planner is built
there from its method name (never pickled) and the task returns the episode's record, an error
record instead of raising."""

from __future__ import annotations

import traceback

from lrmpc.sim.faults import ObservationFaults

#: Fields every record gets from the run's reliability settings and the episode's guard and injector.
RELIABILITY_FIELDS: tuple[str, ...] = (
    "obs_noise",
    "obs_noise_mode",
    "dropout",
    "latency_steps",
    "glitch",
    "decision_budget_ms",
    "n_nonfinite_observations",
    "n_planner_errors",
    "n_invalid_actions",
    "n_over_budget",
    "n_dropped_detections",
    "planner_error",
)


def run_one(
    method: str,
    scenario,
    seed: int,
    episode: int,
    faults: dict | None = None,
    decision_budget_ms: float | None = None,
    overrides: dict | None = None,
    spec=None,
) -> dict:
    """The record of episode ``episode`` of ``method`` in ``scenario`` (with observation ``faults``, a dict
    of :class:`~lrmpc.sim.faults.ObservationFaults`, and the guard's ``decision_budget_ms``); an
    ``outcome: "error"`` record (with ``error`` and ``traceback``) if anything raises outside the
    planner's decisions (which the guard turns into fallbacks). ``spec``: the method's
    :class:`~lrmpc.planning.registry.PlannerSpec` when it was registered at run time in the parent
    process (:func:`~lrmpc.planning.registry.shipped_spec`). Never raises an ``Exception``."""
    try:
        from lrmpc.eval.episode import run_episode
        from lrmpc.eval.metrics import episode_record
        from lrmpc.planning.registry import adopt, make_planner

        adopt(spec)

        obs_faults = ObservationFaults.from_dict(faults)
        trace = run_episode(
            make_planner(method, **(overrides or {})),
            scenario,
            seed=seed,
            episode=episode,
            faults=obs_faults,
            decision_budget_ms=decision_budget_ms,
        )
        record = dict(episode_record(trace))
        record.update(reliability_fields(trace))
    except Exception as exc:
        return error_record(method, scenario.name, episode, seed, exc)
    # the run's key: the registry name (the planner's own, given at construction), the scenario asked for
    record.update(scenario=scenario.name, episode=episode, seed=seed)
    return record


def reliability_fields(trace) -> dict:
    """The :data:`RELIABILITY_FIELDS` of one episode trace."""
    f, g, c = trace.faults, trace.guard_counts, trace.fault_counts
    return {
        "obs_noise": float(f.get("noise_sigma", 0.0)),
        "obs_noise_mode": str(f.get("noise_mode", "relative")),
        "dropout": float(f.get("dropout", 0.0)),
        "latency_steps": int(f.get("latency_steps", 0)),
        "glitch": float(f.get("glitch", 0.0)),
        "decision_budget_ms": trace.decision_budget_ms,
        "n_nonfinite_observations": int(g.get("nonfinite_observation", 0)),
        "n_planner_errors": int(g.get("planner_error", 0)),
        "n_invalid_actions": int(g.get("invalid_action", 0)),
        "n_over_budget": int(g.get("over_budget", 0)),
        "n_dropped_detections": int(c.get("dropped", 0)),
        "planner_error": trace.planner_error,
    }


def error_record(method: str, scenario: str, episode: int, seed: int, exc: BaseException) -> dict:
    """The record of an episode that raised ``exc``."""
    tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    return {
        "method": method,
        "scenario": scenario,
        "episode": episode,
        "seed": seed,
        "outcome": "error",
        "error": f"{type(exc).__name__}: {exc}",
        "traceback": tb[-4000:],
    }
