"""Decision time against crowd size: a planner's per-decision median and p99 where the robot senses
about N humans, with the share of each stage (risk scoring, prediction + MPC solve).

    .venv/bin/python benchmarks/decision_scaling.py [--method lr-mpc] [--humans 5,30,60,100]
        [--episodes 3] [--seed 21] [--steps 120]

Each world is an open 30 x 30 m arena with a 15 m sensor and N social-force walkers unaware of the
robot, so that nearly all of them are sensed at once (the column ``sensed`` gives the mean sensed
count per decision). Episodes run through :func:`lrmpc.eval.episode.run_episode` (guarded, with the
planner's ``prepare`` before the first decision, as in every benchmark) on a training seed, at most
``--steps`` decisions each. The numbers are per decision, pooled over the episodes; ``first`` is
the median over episodes of the first decision of a freshly built planner, in ms and in control
periods (``dt`` = 0.25 s). One process, one BLAS thread; a ratio column compares p99 with the median
(what stays stable when the machine is loaded).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # before numpy
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402

import numpy as np  # noqa: E402


def world(n_humans: int, steps: int, dt: float = 0.25):
    from lrmpc.sim.scenario import scenario_from_dict

    return scenario_from_dict(
        {
            "name": f"open-30x30-15m-{n_humans}",
            "arena_size": [30.0, 30.0],
            "dt": dt,
            "time_limit": steps * dt,
            "robot": {"start": [-12.0, -12.0], "goal": [12.0, 12.0], "sensing_range": 15.0},
            "crowd": {"n_humans": [n_humans, n_humans], "model": "sf", "aware": False},
        }
    )


def measure(method: str, n_humans: int, episodes: int, seed: int, steps: int) -> dict:
    from lrmpc.eval.episode import run_episode
    from lrmpc.planning.registry import make_planner

    scenario = world(n_humans, steps)
    ms, risk, mpc, first, sensed = [], [], [], [], []
    for k in range(episodes):
        trace = run_episode(make_planner(method), scenario, seed=seed, episode=k)
        ms.extend(trace.decision_ms)
        first.append(trace.decision_ms[0])
        sensed.extend(trace.visible.sum(axis=1)[: len(trace.decision_ms)])
        for s in trace.risk_stats:
            if s and "stage_ms" in s:
                risk.append(s["stage_ms"]["risk"])
                mpc.append(s["stage_ms"]["mpc"])
    ms = np.asarray(ms)
    med, p99 = float(np.median(ms)), float(np.percentile(ms, 99))
    return {
        "humans": n_humans,
        "sensed": float(np.mean(sensed)),
        "decisions": len(ms),
        "median_ms": med,
        "p99_ms": p99,
        "p99_over_median": p99 / med,
        "risk_ms": float(np.median(risk)) if risk else float("nan"),
        "mpc_ms": float(np.median(mpc)) if mpc else float("nan"),
        "first_ms": float(np.median(first)),
        "first_periods": float(np.median(first)) / (1e3 * scenario.dt),
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--method", default="lr-mpc")
    p.add_argument("--humans", default="5,30,60,100", help="comma-separated crowd sizes")
    p.add_argument("--episodes", type=int, default=3)
    p.add_argument("--seed", type=int, default=21, help="a training seed (never 0)")
    p.add_argument("--steps", type=int, default=120, help="decisions per episode at most")
    a = p.parse_args(argv)
    if a.seed == 0:
        p.error("--seed 0 is the evaluation seed")
    rows = [measure(a.method, int(n), a.episodes, a.seed, a.steps) for n in a.humans.split(",")]
    cols = list(rows[0])  # the columns of measure(), in its order
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in rows:
        print("| " + " | ".join(f"{r[c]:.2f}" if isinstance(r[c], float) else str(r[c]) for c in cols) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
