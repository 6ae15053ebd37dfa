"""Fault sweep: success rate and zone ratios of every method under each observation-fault level.

Usage: python benchmarks/fault_sweep.py [--methods orca,sf,hr-mpc,attn-rnn] [--scenarios all]
       [--episodes 6] [--workers 2] [--out runs/fault_sweep] [--resume]

Each fault level (:data:`LEVELS`; see :mod:`lrmpc.sim.faults` for the definitions: relative noise is a
fraction of each human's range and speed, ``m`` noise is absolute) is one ordinary benchmark run in
``OUT/<level>/`` (``config.json`` + ``episodes.jsonl``, resumable with ``--resume``), the same as
``lrmpc benchmark --obs-noise ... --dropout ... --latency-steps ... --glitch ...``. Every level meets
the same crowds (episode ``i`` of a scenario is the same for all levels and methods).

``--methods`` defaults to every registry method whose planner can be built here (others are skipped
with a note on stderr). Output: ``OUT/fault_sweep.md`` (and ``.json``), written atomically: per method and level, pooled over
the scenarios, the success rate with its 95% Wilson interval, the collision rate, the Zone Entry
Ratios (intimate, personal, social) and Zone Time Ratios (intimate, personal) as
:mod:`lrmpc.eval.aggregate` defines them, and the guard's fallbacks per episode.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from functools import partial
from pathlib import Path

from lrmpc.eval.aggregate import summarize_cell
from lrmpc.eval.runner import plan_benchmark, read_records, run_benchmark
from lrmpc.io import write_atomic
from lrmpc.planning.registry import buildable_methods
from lrmpc.sim.faults import ObservationFaults

LEVELS: dict[str, ObservationFaults] = {
    "none": ObservationFaults(),
    "noise-5pct": ObservationFaults(noise_sigma=0.05),
    "noise-20pct": ObservationFaults(noise_sigma=0.20),
    "noise-0.3m": ObservationFaults(noise_sigma=0.3, noise_mode="absolute"),
    "dropout-0.3": ObservationFaults(dropout=0.3),
    "dropout-0.6": ObservationFaults(dropout=0.6),
    "latency-2": ObservationFaults(latency_steps=2),
    "latency-5": ObservationFaults(latency_steps=5),
    "glitch-0.1": ObservationFaults(glitch=0.1),
}

COLUMNS = (
    ("SR %", "sr", 100),
    ("coll %", "collision_rate", 100),
    ("ER int", "zone_intimate_entry_ratio", 1),
    ("ER pers", "zone_personal_entry_ratio", 1),
    ("ER soc", "zone_social_entry_ratio", 1),
    ("TR int", "zone_intimate_time_ratio", 1),
    ("TR pers", "zone_personal_time_ratio", 1),
    ("fallbacks/ep", "n_fallbacks_mean", 1),
)


def _fmt(value, scale) -> str:
    if value is None:
        return "-"
    return f"{value * scale:.0f}" if scale == 100 else f"{value:.3f}"


def table(rows: list[dict]) -> str:
    head = ["method", "faults", "n", *(c[0] for c in COLUMNS), "SR 95% CI"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * 2 + "---:|" * (len(head) - 2)]
    for r in rows:
        ci = f"{100 * r['sr_ci_low']:.0f}-{100 * r['sr_ci_high']:.0f}" if r.get("sr_ci_low") is not None else "-"
        cells = [r["method"], r["faults"], str(r["n_episodes"]), *(_fmt(r.get(k), s) for _, k, s in COLUMNS), ci]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", default=None, help="default: every registry method that can be built")
    parser.add_argument("--scenarios", default="all")
    parser.add_argument("--episodes", type=int, default=6, help="episodes per method, scenario and level")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--levels", default=",".join(LEVELS), help=f"subset of {','.join(LEVELS)}")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("runs/fault_sweep"))
    parser.add_argument("--resume", action="store_true")
    args = parser.parse_args(argv)
    methods = (
        ",".join(buildable_methods(warn=partial(print, file=sys.stderr))) if args.methods is None else args.methods
    )
    levels = [x.strip() for x in args.levels.split(",") if x.strip()]
    unknown = [x for x in levels if x not in LEVELS]
    if unknown:
        parser.error(f"unknown level {unknown[0]!r}; known: {', '.join(LEVELS)}")
    plans = {
        name: plan_benchmark(
            methods,
            args.scenarios,
            seed=args.seed,
            episodes=args.episodes,
            workers=args.workers,
            faults=LEVELS[name],
        )
        for name in levels
    }  # everything validated before the first episode
    rows, t0 = [], time.perf_counter()
    for name, plan in plans.items():
        out = args.out / name
        result = run_benchmark(plan, out, resume=args.resume)
        print(
            f"fault_sweep: {name} ({LEVELS[name].label()}): ran {result.n_run} episode(s), "
            f"{result.n_errors} error(s), {time.perf_counter() - t0:.0f} s",
            file=sys.stderr,
            flush=True,
        )
        records, _ = read_records(out / "episodes.jsonl")
        for method in plan.methods:
            cell = summarize_cell(method, "all", [r for r in records if r["method"] == method])
            rows.append({"faults": name, "label": LEVELS[name].label(), **cell})
    rows.sort(key=lambda r: (plans[r["faults"]].methods.index(r["method"]), levels.index(r["faults"])))
    first = next(iter(plans.values()))
    text = "\n".join(
        [
            "# Fault sweep",
            "",
            f"Methods {', '.join(first.methods)}; scenarios {', '.join(first.scenario_names)}; "
            f"{args.episodes} episodes per scenario and level (seed {args.seed}), pooled over the scenarios.",
            "Levels: " + "; ".join(f"`{n}` = {LEVELS[n].label()}" for n in levels) + ".",
            "Relative noise: std = fraction x range (positions), x speed (velocities); `m`: absolute m and m/s.",
            "ER = Zone Entry Ratio, TR = Zone Time Ratio (lrmpc.eval.aggregate); fallbacks/ep: guarded decisions.",
            "",
            table(rows),
            "",
        ]
    )
    args.out.mkdir(parents=True, exist_ok=True)
    write_atomic(args.out / "fault_sweep.md", text)
    write_atomic(args.out / "fault_sweep.json", json.dumps(rows, indent=1, default=str) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
