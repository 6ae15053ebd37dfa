"""Soak test: thousands of guarded episodes in one process; 0 crashes and stable memory expected.

Usage: python benchmarks/soak.py [--episodes 2000] [--methods orca,sf,hr-mpc,attn-rnn] [--out runs/soak]

``--methods`` defaults to every registry method whose planner can be built here (the others are
named on stderr and skipped).

Episode ``i`` runs method ``methods[i % M]`` on scenario ``scenarios[(i // M) % 4]`` under fault level
``LEVELS[(i // 4M) % L]`` (none, the paper's 5% noise, dropout + latency, NaN glitches: the guard is
soaked too), with episode index ``i`` (seed 0), in this one process, sequentially, so that a leak
shows up in this process's memory. A *crash* is an exception escaping ``run_episode`` (the guard
turns planner exceptions into counted fallbacks; those are reported separately).

Memory: the resident set size (RSS, ``/proc/self/statm``) and the peak RSS so far
(``resource.getrusage(RUSAGE_SELF).ru_maxrss``) after the first ``--warmup`` episodes (imports,
solver builds and model loads are done by then: the "start" figure) and at the end; the RSS is also
sampled every ``--sample-every`` episodes, and the report gives the growth per 1,000 episodes from a
least-squares line through the samples after the warm-up. Results: ``OUT/soak.json`` and
``OUT/soak.md``, written atomically.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time
import traceback
from functools import partial
from pathlib import Path

import numpy as np

from lrmpc.eval.episode import run_episode
from lrmpc.io import write_atomic
from lrmpc.planning.registry import buildable_methods, make_planner
from lrmpc.sim.faults import ObservationFaults
from lrmpc.sim.scenario import SCENARIO_NAMES, load_scenario

LEVELS = (
    ("none", ObservationFaults()),
    ("noise 5%", ObservationFaults(noise_sigma=0.05)),
    ("dropout 0.2 + latency 2", ObservationFaults(dropout=0.2, latency_steps=2)),
    ("glitch 0.05", ObservationFaults(glitch=0.05)),
)


def rss_mb() -> float:
    """Current resident set size of this process in MiB."""
    with open("/proc/self/statm") as fh:
        pages = int(fh.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far in MiB (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=2000)
    parser.add_argument("--methods", default=None, help="default: every registry method that can be built")
    parser.add_argument("--warmup", type=int, default=100, help="episodes before the 'start' memory figure")
    parser.add_argument("--sample-every", type=int, default=50)
    parser.add_argument("--out", type=Path, default=Path("runs/soak"))
    args = parser.parse_args(argv)
    methods = (
        buildable_methods(warn=partial(print, file=sys.stderr))
        if args.methods is None
        else [m.strip() for m in args.methods.split(",") if m.strip()]
    )
    for m in methods:
        make_planner(m)  # unknown method: fail before the first episode
    scenarios = [load_scenario(s) for s in SCENARIO_NAMES]
    args.out.mkdir(parents=True, exist_ok=True)

    n_m, n_s = len(methods), len(scenarios)
    crashes, samples = [], []
    per_method: dict[str, dict] = {
        m: {"episodes": 0, "success": 0, "collision": 0, "timeout": 0, "fallbacks": 0, "planner_errors": 0}
        for m in methods
    }
    start = {}
    t0 = time.perf_counter()
    for i in range(args.episodes):
        method = methods[i % n_m]
        scenario = scenarios[(i // n_m) % n_s]
        level, faults = LEVELS[(i // (n_m * n_s)) % len(LEVELS)]
        stats = per_method[method]
        stats["episodes"] += 1
        try:
            trace = run_episode(make_planner(method), scenario, seed=0, episode=i, faults=faults)
        except Exception as exc:  # noqa: BLE001 (counting crashes is the point)
            crashes.append(
                {
                    "episode": i,
                    "method": method,
                    "scenario": scenario.name,
                    "faults": level,
                    "error": f"{type(exc).__name__}: {exc}",
                    "traceback": traceback.format_exc()[-2000:],
                }
            )
            continue
        stats[trace.outcome] += 1
        stats["fallbacks"] += int(np.count_nonzero(trace.fallbacks))
        stats["planner_errors"] += int(trace.guard_counts.get("planner_error", 0))
        done = i + 1
        if done == args.warmup:
            start = {"after_episodes": done, "rss_mb": rss_mb(), "peak_rss_mb": peak_rss_mb()}
        if done % args.sample_every == 0 or done == args.episodes:
            samples.append((done, rss_mb()))
            print(
                f"soak: {done}/{args.episodes} episodes, {len(crashes)} crash(es), RSS {samples[-1][1]:.1f} MiB, "
                f"peak {peak_rss_mb():.1f} MiB, {time.perf_counter() - t0:.0f} s",
                file=sys.stderr,
                flush=True,
            )
    end = {"after_episodes": args.episodes, "rss_mb": rss_mb(), "peak_rss_mb": peak_rss_mb()}
    after = [(n, r) for n, r in samples if n >= args.warmup]
    slope = float(np.polyfit([n for n, _ in after], [r for _, r in after], 1)[0]) * 1000 if len(after) >= 2 else None
    result = {
        "episodes": args.episodes,
        "methods": methods,
        "scenarios": [s.name for s in scenarios],
        "fault_levels": {name: f.to_dict() for name, f in LEVELS},
        "crashes": len(crashes),
        "crash_details": crashes[:20],
        "memory_start": start,
        "memory_end": end,
        "rss_growth_mb_per_1000_episodes": slope,
        "rss_samples": samples,
        "per_method": per_method,
        "wall_s": time.perf_counter() - t0,
    }
    write_atomic(args.out / "soak.json", json.dumps(result, indent=1) + "\n")
    lines = [
        f"# Soak: {args.episodes} episodes, {len(crashes)} crash(es)",
        "",
        f"Methods {', '.join(methods)}; scenarios {', '.join(s.name for s in scenarios)}; fault levels "
        f"{'; '.join(name for name, _ in LEVELS)}; one process, {result['wall_s']:.0f} s.",
        "",
        "| memory | after episodes | RSS MiB | peak RSS MiB |",
        "|---|---:|---:|---:|",
    ]
    for label, m in (("start", start), ("end", end)):
        if m:
            lines.append(f"| {label} | {m['after_episodes']} | {m['rss_mb']:.1f} | {m['peak_rss_mb']:.1f} |")
    if slope is not None:
        lines += ["", f"RSS growth after the warm-up: {slope:+.2f} MiB per 1,000 episodes (least squares)."]
    half = [r for n, r in samples if n >= args.episodes // 2]
    if len(half) >= 2:
        lines.append(
            f"RSS over the second half ({args.episodes // 2} -> {args.episodes} episodes): {half[0]:.1f} -> "
            f"{half[-1]:.1f} MiB ({half[-1] - half[0]:+.1f} MiB) (steps between flat stretches fit an allocator high-water "
            f"mark; a steady slope would point to a leak)."
        )
    lines += ["", "| method | episodes | success | collision | timeout | fallbacks | planner errors |"]
    lines.append("|---|---:|---:|---:|---:|---:|---:|")
    for m, s in per_method.items():
        lines.append(
            f"| {m} | {s['episodes']} | {s['success']} | {s['collision']} | {s['timeout']} | {s['fallbacks']} "
            f"| {s['planner_errors']} |"
        )
    write_atomic(args.out / "soak.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 1 if crashes else 0


if __name__ == "__main__":
    sys.exit(main())
