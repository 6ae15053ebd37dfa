"""``lrmpc demo``: run one episode, print its outcome and write an animation, a picture and metrics."""

from __future__ import annotations

import json
from pathlib import Path

from lrmpc.planning.registry import DEFAULT_METHOD


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="run one episode and write episode.gif, trajectory.png and metrics.json")
    p.add_argument("--method", default=DEFAULT_METHOD, help=f"method name (default: {DEFAULT_METHOD})")
    p.add_argument("--scenario", default="obstacle-unaware", help="scenario name or .yaml/.json file")
    p.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    p.add_argument("--episode", type=int, default=0, help="episode index (default 0)")
    p.add_argument("--out", type=Path, default=Path("runs/demo"), help="output directory (default runs/demo)")
    p.set_defaults(run=run)


def run(args) -> int:
    from lrmpc.eval.episode import run_episode
    from lrmpc.planning.registry import make_planner
    from lrmpc.sim.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    planner = make_planner(args.method)
    trace = run_episode(planner, scenario, seed=args.seed, episode=args.episode, explain=True)
    args.out.mkdir(parents=True, exist_ok=True)
    import numpy as np

    length = float(np.linalg.norm(np.diff(trace.robot_positions, axis=0), axis=1).sum())
    metrics = {"method": trace.method, "scenario": scenario.name, "seed": args.seed, "episode": args.episode,
               "outcome": trace.outcome, "time_s": trace.time_s, "path_length_m": length}
    (args.out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    print(f"{trace.method} in {scenario.name}: {trace.outcome} after {trace.time_s:.2f} s, path {length:.2f} m")
    return 0
