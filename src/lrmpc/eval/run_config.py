"""A benchmark run's ``config.json``: what it holds (:func:`resolved_config`) and whether a plan may
continue the run stored there (:func:`check_resume_config`; records are keyed by name, so the same
methods and scenarios in another order are the same run)."""

from __future__ import annotations

import datetime as _dt
import json
import math

from lrmpc.eval.executors import START_METHOD
from lrmpc.eval.records import dump_json
from lrmpc.io import provenance
from lrmpc.sim.faults import NO_FAULTS


def resolved_config(plan) -> dict:
    """What ``config.json`` holds for ``plan`` (a :class:`~lrmpc.eval.runner.BenchmarkPlan`): the run's identity plus episodes, workers, versions and start time."""
    return {
        **plan.identity(),
        "episodes": plan.episodes,
        "workers": plan.workers,
        **provenance(),
        "start_method": START_METHOD,
        "backend": {"name": plan.backend, **({"address": plan.address} if plan.backend == "ray" else {})},
        "start_time": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }


def _differences(stored: dict, current: dict, prefix: str = "") -> list[str]:
    """Dotted paths where two JSON-like values differ."""
    if isinstance(stored, dict) and isinstance(current, dict):
        diffs = []
        for key in list(stored) + [k for k in current if k not in stored]:
            if key not in stored:
                diffs.append(f"{prefix}{key} (not in the stored run)")
            elif key not in current:
                diffs.append(f"{prefix}{key} (only in the stored run)")
            else:
                diffs.extend(_differences(stored[key], current[key], f"{prefix}{key}."))
        return diffs
    if isinstance(stored, (list, tuple)) and isinstance(current, (list, tuple)) and len(stored) == len(current):
        return [d for i, (a, b) in enumerate(zip(stored, current)) for d in _differences(a, b, f"{prefix}{i}.")]
    if _json_equal(stored, current):
        return []
    return [f"{prefix.rstrip('.')} (stored {stored!r}, now {current!r})"]


def _json_equal(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def check_resume_config(stored: dict, plan) -> list[str]:
    """Why ``plan`` cannot continue the run stored as ``stored`` (empty list: it can)."""
    current = json.loads(dump_json(plan.identity()))
    problems = []
    # the same methods and scenarios in another order are the same run (records are keyed by name)
    if set(stored.get("methods", {})) != set(current["methods"]):
        problems.append(f"methods: stored {','.join(stored.get('methods', {}))}, now {','.join(current['methods'])}")
    else:
        problems += [f"method setting {d}" for d in _differences(stored["methods"], current["methods"])]
    if set(stored.get("scenarios", {})) != set(current["scenarios"]):
        problems.append(
            f"scenarios: stored {','.join(stored.get('scenarios', {}))}, now {','.join(current['scenarios'])}"
        )
    else:
        problems += [f"scenario definition {d}" for d in _differences(stored["scenarios"], current["scenarios"])]
    if stored.get("seed") != current["seed"]:
        problems.append(f"seed: stored {stored.get('seed')}, now {current['seed']}")
    stored_faults = stored.get("faults", NO_FAULTS.to_dict())  # a run stored without faults had none
    problems += [f"fault setting {d}" for d in _differences(stored_faults, current["faults"])]
    if not _json_equal(stored.get("decision_budget_ms"), current["decision_budget_ms"]):
        problems.append(
            f"decision_budget_ms: stored {stored.get('decision_budget_ms')}, now {current['decision_budget_ms']}"
        )
    if isinstance(stored.get("episodes"), int) and plan.episodes < stored["episodes"]:
        problems.append(f"episodes: stored {stored['episodes']}, now {plan.episodes} (can only grow)")
    return problems
