"""``lrmpc demo``: run one episode, print its outcome and write an animation, a picture and metrics."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

from lrmpc.cli.common import CliError, add_artefact_arguments, artefact_options, make_out_dir
from lrmpc.io import staged_files
from lrmpc.planning.registry import DEFAULT_METHOD


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="run one episode and write episode.gif, trajectory.png and metrics.json")
    from lrmpc.planning.registry import listed_methods

    p.add_argument(
        "--method",
        default=DEFAULT_METHOD,
        help=f"method name ({', '.join(listed_methods())}; default: {DEFAULT_METHOD})",
    )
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
    p.add_argument(
        "--mp4",
        action="store_true",
        help="also write episode.mp4 (H.264, for slides; needs lrmpc[video])",
    )
    p.add_argument(
        "--mcap",
        action="store_true",
        help="also write episode.mcap (ROS 2 messages for Foxglove and ros2 bag; needs lrmpc[mcap])",
    )
    p.set_defaults(run=run)


def run(args) -> int:
    from lrmpc.eval.episode import run_episode
    from lrmpc.planning.registry import make_planner
    from lrmpc.sim.scenario import load_scenario

    if args.fps <= 0:
        raise ValueError(f"--fps must be positive, got {args.fps}")
    if args.max_frames < 2:
        raise ValueError(f"--max-frames must be at least 2, got {args.max_frames}")
    if args.mcap:
        from lrmpc.eval.recording import require_mcap

        require_mcap()
    if args.mp4:
        from lrmpc.eval.render import require_ffmpeg

        require_ffmpeg()
    scenario = load_scenario(args.scenario)
    overrides = artefact_options(args, [args.method]).get(args.method, {})
    planner = make_planner(args.method, **overrides)
    out = make_out_dir(args.out)
    names = ["episode.gif", "trajectory.png", "metrics.json"]
    names += ["episode.mp4"] * bool(args.mp4) + ["episode.mcap"] * bool(args.mcap)
    with contextlib.ExitStack() as stack:
        with _writable(out, out):  # checked before the episode runs
            files = stack.enter_context(staged_files(out, names))  # all of them or none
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
        print(f"{trace.method} in {scenario.name}: {trace.outcome} after {trace.time_s:.2f} s, path {length:.2f} m")
        with _writable(out / "metrics.json", out):
            files["metrics.json"].write_text(json.dumps(metrics, indent=2) + "\n")
        with _writable(out / "trajectory.png", out):
            render.draw_trajectory(trace, files["trajectory.png"])
        for name in ("episode.gif", "episode.mp4"):
            if name in files:
                with _writable(out / name, out):
                    render.animate_episode(trace, files[name], fps=args.fps, max_frames=args.max_frames)
        if "episode.mcap" in files:
            from lrmpc.eval.recording import write_mcap

            with _writable(out / "episode.mcap", out):
                write_mcap(trace, files["episode.mcap"])
    print(f"wrote {', '.join(str(out / n) for n in names)}")
    return 0


@contextlib.contextmanager
def _writable(target: Path, out: Path):
    """An ``OSError`` in the block (disk full, no permission) as one line naming ``target``, the path the
    user asked for (not a temporary file); nothing of the set is left in ``out``."""
    try:
        yield
    except OSError as exc:
        raise CliError(f"cannot write {target}: {exc.strerror or exc}; nothing was written to {out}") from exc
