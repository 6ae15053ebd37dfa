"""Decision latency of HR-MPC (sampling + risk + MPC) with 5, 15, 30 visible humans, per solver.

    .venv/bin/python benchmarks/hr_mpc_latency.py --steps 200 --runs 3

Worst case: every human stays inside the 5 m sensing range. Humans walk at constant velocity
(0.5-1 m/s, unaware of the robot) through the robot's neighbourhood and re-enter on the 4.5 m
circle when they leave it. The observation sequences are recorded once (robot driven by the
default planner), then *replayed* identically for each solver, so both solve the same problems
(each with its own warm start). Each planner's NLP is built before the timing starts (the build
is not a decision). Single process: run it on an otherwise quiet core if possible.
Prints median / p95 / p99 / max ms, MPC-only median, fallback rate (any fallback / brakes only),
and the ratios of the medians and p99s. ``--set`` gives MPC overrides for every solver (JSON).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from lrmpc.planning.hr_mpc import HRMPCPlanner
from lrmpc.sim.geometry import integrate_single_integrator
from lrmpc.sim.types import HumanArrays, Observation, RobotState, StaticObstacles


def _spawn(rng, center, n):
    a = rng.uniform(0, 2 * np.pi, n)
    pos = center + 4.5 * np.stack([np.cos(a), np.sin(a)], 1)
    heading = a + np.pi + rng.uniform(-1.0, 1.0, n)
    vel = rng.uniform(0.5, 1.0, n)[:, None] * np.stack([np.cos(heading), np.sin(heading)], 1)
    return pos, vel


def record(n_humans, steps, seed, planner, dt=0.25):
    """Observation sequence with ``n_humans`` always visible; the robot follows ``planner``."""
    rng = np.random.default_rng(seed)
    robot = np.zeros(2)
    goal = np.array([1000.0, 0.0])  # always away: the crowd moves with the robot
    a = rng.uniform(0, 2 * np.pi, n_humans)
    r = rng.uniform(1.2, 4.5, n_humans)
    pos = np.stack([r * np.cos(a), r * np.sin(a)], 1)
    _, vel = _spawn(rng, robot, n_humans)
    planner.reset(seed=seed)
    observations, v = [], np.zeros(2)
    for k in range(steps):
        obs = Observation(
            k * dt,
            RobotState(robot.copy(), v.copy(), 0.3, 1.0, goal),
            HumanArrays(pos.copy(), vel.copy(), np.full(n_humans, 0.3), np.arange(n_humans)),
            StaticObstacles(),
            dt,
            5.0,
        )
        observations.append(obs)
        v = planner.act(obs).velocity
        robot = integrate_single_integrator(robot, v, dt)
        pos = integrate_single_integrator(pos, vel, dt)
        out = np.linalg.norm(pos - robot, axis=1) > 4.9
        if out.any():
            pos[out], vel[out] = _spawn(rng, robot, int(out.sum()))
    return observations


def replay(planner, observations):
    planner.reset(seed=0)
    ms, mpc_ms, fb, brake = [], [], [], []
    for obs in observations:
        t0 = time.perf_counter()
        a = planner.act(obs, explain=True)
        ms.append((time.perf_counter() - t0) * 1e3)
        mpc_ms.append(a.explanation["mpc_solve_ms"])
        fb.append(a.fallback)
        brake.append(a.explanation["mpc_fallback"] == "brake")
    return np.array(ms), np.array(mpc_ms), np.array(fb), np.array(brake)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--humans", default="5,15,30")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--solvers", default="fatrop,ipopt")
    ap.add_argument("--horizon", type=int, default=None)
    ap.add_argument("--set", default="{}", help="JSON MPC overrides, e.g. '{\"n_human_slots\": 30}'")
    args = ap.parse_args(argv)
    solvers = args.solvers.split(",")
    mpc = json.loads(args.set)
    if args.horizon is not None:
        mpc["horizon"] = args.horizon
    planners = {s: HRMPCPlanner.from_overrides(mpc={**mpc, "solver": s}) for s in solvers}
    for p in planners.values():
        p._controller_for(0.25)  # build the NLP now, not in the first timed decision
    driver = planners[solvers[0]]
    c = driver.config.mpc
    print(
        f"horizon {c.horizon}, {c.n_human_slots} human slots ({c.slot_priority}), overrides {json.dumps(mpc)}, "
        f"{args.runs} runs x {args.steps} decisions per N; times in ms"
    )
    print(
        f"{'N':>3} {'solver':7} {'median':>7} {'p95':>7} {'p99':>7} {'max':>7} {'mpc med':>8} "
        f"{'fallback%':>9} {'brake%':>7}"
    )
    for n in (int(x) for x in args.humans.split(",")):
        seqs = [record(n, args.steps, 100 * n + i, driver) for i in range(args.runs)]
        medians, p99s = {}, {}
        for s in solvers:
            parts = [replay(planners[s], seq) for seq in seqs]
            ms, mpc_ms, fb, br = (np.concatenate(x) for x in zip(*parts))
            medians[s], p99s[s] = np.median(ms), np.percentile(ms, 99)
            print(
                f"{n:3d} {s:7} {np.median(ms):7.2f} {np.percentile(ms, 95):7.2f} {np.percentile(ms, 99):7.2f} "
                f"{ms.max():7.2f} {np.median(mpc_ms):8.2f} {100 * fb.mean():9.2f} {100 * br.mean():7.2f}"
            )
        if len(solvers) > 1:
            a, b = solvers[1], solvers[0]
            print(f"    ratio {a}/{b}: median {medians[a] / medians[b]:.2f}x, p99 {p99s[a] / p99s[b]:.2f}x")


if __name__ == "__main__":
    main()
