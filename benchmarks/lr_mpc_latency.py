"""Decision latency of LR-MPC (candidates + features + PENN + filters + MPC) with 5, 15, 30 visible humans.

    .venv/bin/python benchmarks/lr_mpc_latency.py --steps 200 --runs 3 [--checkpoint PATH]

The observation sequences are those of ``benchmarks/hr_mpc_latency.py`` (every human inside the
5 m sensing range, constant-velocity walkers re-entering on the 4.5 m circle; recorded once with
HR-MPC driving, then replayed identically). The scene is unbounded with a far goal, so the guide is
``"goal"`` here (the Multi-RRT guide re-plans in the background of the episode and is not part of a
decision's critical path in the same way; its cost is measured by ``benchmarks/multi_rrt_bench.py``).
The recorded goal is 1000 m away, far outside the PENN's training data (goal distances 0.3-22 m),
where the epistemic filter rightly rejects every candidate and each decision falls back to the
heuristic; so the replay moves the goal to ``--goal-distance`` (15 m) ahead of the robot in the same
direction, keeping the decisions in distribution. That goal never comes closer, which the progress
check would take for a stall (and score the candidates of the next 5 s with the heuristic): it is
off here (``stall_window_s = 0``).
Single process, one thread. Prints, in ms: full decision median / p95 / p99 / max, the PENN part
(feature vectors + NumpyPENN batch) median and its share of the median decision, the filters'
median, the MPC solve median, and the fallback rate (filter fallbacks and MPC fallbacks).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # before numpy: see lrmpc.cli.main
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402


def _hr_latency_module():
    path = Path(__file__).with_name("hr_mpc_latency.py")
    spec = importlib.util.spec_from_file_location("hr_mpc_latency", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _near_goal(obs, distance: float):
    """``obs`` with the goal moved to ``distance`` m from the robot along the robot -> goal direction."""
    import dataclasses

    r = obs.robot
    d = np.asarray(r.goal, float) - r.position
    goal = r.position + distance * d / max(float(np.hypot(*d)), 1e-9)
    return dataclasses.replace(obs, robot=dataclasses.replace(r, goal=goal))


def main(argv=None):
    from lrmpc.learning import learned_risk
    from lrmpc.learning.features import candidate_features
    from lrmpc.planning.hr_mpc import HRMPCPlanner
    from lrmpc.planning.lr_mpc import LRMPCPlanner

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--humans", default="5,15,30")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--checkpoint", default=None)
    ap.add_argument("--goal-distance", type=float, default=15.0, help="m ahead of the robot (see above)")
    args = ap.parse_args(argv)
    hr = _hr_latency_module()
    driver = HRMPCPlanner()
    planner = LRMPCPlanner.from_overrides(checkpoint=args.checkpoint, guide="goal", stall_window_s=0)
    timers = {"penn": [], "filters": []}
    predict, filt = planner.risk_model.penn.predict, learned_risk.filter_candidates

    class TimedPENN:
        def predict(self, x):
            t = time.perf_counter()
            out = predict(x)
            timers["penn"][-1] += time.perf_counter() - t
            return out

    def timed_filter(*a, **k):
        t = time.perf_counter()
        out = filt(*a, **k)
        timers["filters"].append(time.perf_counter() - t)
        return out

    planner.risk_model.penn = TimedPENN()
    learned_risk.filter_candidates = timed_filter
    import lrmpc.learning.features as feats

    def timed_features(*a, **k):
        t = time.perf_counter()
        out = candidate_features(*a, **k)
        timers["penn"].append(time.perf_counter() - t)
        return out

    feats.candidate_features = timed_features
    print(f"{args.runs} runs x {args.steps} decisions per N; ms; guide 'goal'")
    print(
        f"{'N':>3} {'median':>7} {'p95':>7} {'p99':>7} {'max':>7} {'PENN med':>8} {'share':>6} "
        f"{'filters':>7} {'mpc med':>7} {'filter-fb%':>10} {'mpc-fb%':>8}"
    )
    for n in (int(x) for x in args.humans.split(",")):
        seqs = [
            [_near_goal(o, args.goal_distance) for o in hr.record(n, args.steps, 100 * n + i, driver)]
            for i in range(args.runs)
        ]
        timers["penn"].clear()
        timers["filters"].clear()
        ms, mpc_ms, ffb, mfb = [], [], [], []
        for seq in seqs:
            planner.reset(seed=0)
            for obs in seq:
                t0 = time.perf_counter()
                a = planner.act(obs, explain=True)
                ms.append((time.perf_counter() - t0) * 1e3)
                mpc_ms.append(a.explanation["mpc_solve_ms"])
                ffb.append(a.explanation.get("filter_fallback") is not None)
                mfb.append(a.explanation["mpc_fallback"] is not None)
        ms = np.array(ms)
        penn = 1e3 * np.median(timers["penn"])
        print(
            f"{n:3d} {np.median(ms):7.2f} {np.percentile(ms, 95):7.2f} {np.percentile(ms, 99):7.2f} {ms.max():7.2f} "
            f"{penn:8.3f} {100 * penn / np.median(ms):5.1f}% {1e3 * np.median(timers['filters']):7.3f} "
            f"{np.median(mpc_ms):7.2f} {100 * np.mean(ffb):10.2f} {100 * np.mean(mfb):8.2f}"
        )


if __name__ == "__main__":
    main()
