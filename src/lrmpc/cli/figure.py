"""``lrmpc figure``: the paper's figures. ``lrmpc figure compare`` draws Fig. 9 (methods side by side)."""

from __future__ import annotations

import re
from pathlib import Path


def _csv(text: str) -> list[str]:
    return [part.strip() for part in text.split(",") if part.strip()]


def _times(text: str) -> list[float]:
    try:
        return [float(part) for part in _csv(text)]
    except ValueError:
        raise ValueError(f"--times must be comma-separated numbers (seconds), got {text!r}") from None


def add_parser(sub) -> None:
    p = sub.add_parser("figure", help="draw one of the paper's figures")
    kinds = p.add_subparsers(dest="figure", required=True, metavar="FIGURE")
    c = kinds.add_parser("compare", help="Fig. 9: several methods on the same episode at three time points")
    c.add_argument("--methods", default="orca,sf", help="comma-separated method names (default orca,sf)")
    c.add_argument("--scenario", default="obstacle-unaware", help="scenario name or .yaml/.json file")
    c.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    c.add_argument("--episode", type=int, default=0, help="episode index (default 0)")
    c.add_argument(
        "--times",
        default=None,
        help="comma-separated time points in s (default: three spread over the shortest episode)",
    )
    c.add_argument("--out", type=Path, default=Path("runs/figures"), help="output directory (default runs/figures)")
    c.set_defaults(run=run_compare)


def run_compare(args) -> int:
    from lrmpc.cli.common import make_out_dir
    from lrmpc.pipelines.figures import episode_traces
    from lrmpc.planning.registry import spec
    from lrmpc.sim.scenario import load_scenario

    methods = list(dict.fromkeys(_csv(args.methods)))  # order kept, duplicates dropped
    if not methods:
        raise ValueError("--methods must name at least one method")
    times = _times(args.times) if args.times is not None else None
    if times is not None and (not times or any(t < 0 for t in times)):
        raise ValueError(f"--times must be one or more non-negative numbers, got {args.times!r}")
    scenario = load_scenario(args.scenario)
    for m in methods:  # every name checked before any episode runs
        spec(m)
    out = make_out_dir(args.out)
    traces = episode_traces(
        methods,
        scenario,
        seed=args.seed,
        episode=args.episode,
        on_trace=lambda name, trace: print(f"{name}: {trace.outcome} after {trace.time_s:.2f} s"),
    )

    from lrmpc.eval.render import compare_figure

    safe_name = re.sub(r"[^A-Za-z0-9._-]+", "_", scenario.name)
    path = compare_figure(traces, out / f"compare_{safe_name}_ep{args.episode}.png", times=times)
    print(f"wrote {path}")
    return 0
