"""Core simulator steps per second (robot + crowd + collision checks, no rendering, one core).

Usage: python benchmarks/sim_step_speed.py [--steps 2000] [--repeats 5]

Social-force humans and the paper's static obstacle; the robot is moved just outside the arena
after set-up so that no collision ends the run early (every step still does the full robot-human
and robot-obstacle swept checks; aware humans still compute the robot's force). For each crowd
size N the median over repeats of the wall time per step is reported, and the growth exponent
of the cost between successive N (cost ~ N^k).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from lrmpc.sim import CrowdSim, builtin_scenario
from lrmpc.sim.scenario import CrowdConfig, RobotConfig

SIZES = (5, 15, 30, 100, 200)


def time_steps(n: int, steps: int, aware: bool) -> float:
    """One measurement: seconds per step over ``steps`` steps with ``n`` humans."""
    base = builtin_scenario("obstacle-aware" if aware else "obstacle-unaware")
    scenario = base.replace(
        arena_size=(40.0, 40.0) if n > 30 else base.arena_size,
        time_limit=1e9,
        crowd=CrowdConfig(n_humans=(n, n), aware=aware),
        robot=RobotConfig(start=(-8.0, -8.0), goal=(8.0, 8.0)),
    )
    sim = CrowdSim(scenario, seed=1, episode=0)
    sim.robot_position = np.array([scenario.arena_size[0] / 2 + 3.0, 0.0])
    still = np.zeros(2)
    t0 = time.perf_counter()
    for _ in range(steps):
        if sim.step(still).outcome is not None:
            raise RuntimeError("the episode ended; the benchmark would measure set-up time")
    return (time.perf_counter() - t0) / steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    print(f"{'N':>5} {'aware':>6} {'us/step':>9} {'steps/s':>9} {'growth k':>9}")
    for aware in (False, True):
        prev = None
        for n in SIZES:
            per = float(np.median([time_steps(n, args.steps, aware) for _ in range(args.repeats)]))
            k = "" if prev is None else f"{np.log(per / prev[1]) / np.log(n / prev[0]):.2f}"
            print(f"{n:>5} {str(aware):>6} {per * 1e6:>9.1f} {1 / per:>9.0f} {k:>9}")
            prev = (n, per)


if __name__ == "__main__":
    main()
