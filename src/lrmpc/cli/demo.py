"""``lrmpc demo``: run one episode, print its outcome and write an animation, a picture and metrics."""

from __future__ import annotations

import json
from pathlib import Path

from lrmpc.cli.common import add_artefact_arguments, artefact_options, make_out_dir
from lrmpc.planning.registry import DEFAULT_METHOD


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="run one episode and write episode.gif, trajectory.png and metrics.json")
    p.add_argument("--method", default=DEFAULT_METHOD, help=f"method name (default: {DEFAULT_METHOD})")
    p.add_argument("--scenario", default="obstacle-unaware", help="scenario name or .yaml/.json file")
    p.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    p.add_argument("--episode", type=int, default=0, help="episode index (default 0)")
    p.add_argument("--out", type=Path, default=Path("runs/demo"), help="output directory (default runs/demo)")
    p.add_argument("--fps", type=float, default=10.0, help="GIF frames per second (default 10)")
    p.add_argument(
        "--max-frames",
        type=int,
        default=200,
        help="at most this many GIF frames, spread over the episode (default 200)",
    )
    add_artefact_arguments(p, several=False)
    p.set_defaults(run=run)


def run(args) -> int:
    from lrmpc.eval.episode import run_episode
    from lrmpc.planning.registry import make_planner
    from lrmpc.sim.scenario import load_scenario

    if args.fps <= 0:
        raise ValueError(f"--fps must be positive, got {args.fps}")
    if args.max_frames < 2:
        raise ValueError(f"--max-frames must be at least 2, got {args.max_frames}")
    scenario = load_scenario(args.scenario)
    overrides = artefact_options(args, [args.method]).get(args.method, {})
    planner = make_planner(args.method, **overrides)
    out = make_out_dir(args.out)
    trace = run_episode(planner, scenario, seed=args.seed, episode=args.episode, explain=True)

    from lrmpc.eval import render  # matplotlib only once there is something to draw

    length = render.path_length(trace)
    metrics = {
        "method": trace.method,
        "scenario": scenario.name,
        "seed": args.seed,
        "episode": args.episode,
        "outcome": trace.outcome,
        "time_s": trace.time_s,
        "path_length_m": length,
    }
    with render.atomic_path(out / "metrics.json") as tmp:
        tmp.write_text(json.dumps(metrics, indent=2) + "\n")
    print(f"{trace.method} in {scenario.name}: {trace.outcome} after {trace.time_s:.2f} s, path {length:.2f} m")
    render.draw_trajectory(trace, out / "trajectory.png")
    render.animate_episode(trace, out / "episode.gif", fps=args.fps, max_frames=args.max_frames)
    print(f"wrote {out / 'episode.gif'}, {out / 'trajectory.png'}, {out / 'metrics.json'}")
    return 0
