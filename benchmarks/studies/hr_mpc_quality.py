"""Success rate of ``hr-mpc`` on the paper's four scenarios (own loop over ``run_episode``).

    .venv/bin/python benchmarks/studies/hr_mpc_quality.py --seed 1 --episodes 0:25 --workers 2 \
        --set '{"mpc": {"horizon": 8}}'

Tune on training seeds (1, 2, ...); the evaluation is ``--seed 0 --episodes 0:100``. Prints one
line per scenario: SR, collisions (human/obstacle), timeouts, mean time of successes, fallback
rate and decision latency (median / p99 ms), then the wall time.
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from lrmpc.sim.scenario import SCENARIO_NAMES, builtin_scenario

PAPER_SR = {"free-aware": 93, "obstacle-aware": 89, "free-unaware": 74, "obstacle-unaware": 71}
_PLANNER = None


def _run(job):
    global _PLANNER
    from lrmpc.eval.episode import run_episode
    from lrmpc.planning.hr_mpc import HRMPCPlanner

    overrides, scenario, seed, episode = job
    if _PLANNER is None or _PLANNER[0] != overrides:
        _PLANNER = (overrides, HRMPCPlanner.from_overrides(**json.loads(overrides)))
    tr = run_episode(_PLANNER[1], builtin_scenario(scenario), seed=seed, episode=episode)
    return scenario, episode, tr.outcome, tr.collision_kind, tr.time_s, tr.fallbacks, tr.decision_ms


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--episodes", default="0:25", help="range start:stop")
    ap.add_argument("--scenarios", default="all")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--set", default="{}", help="JSON overrides of HRMPCConfig")
    ap.add_argument("--out", default=None, help="write per-episode results (JSON) here")
    args = ap.parse_args(argv)
    a, b = (int(x) for x in args.episodes.split(":"))
    scenarios = SCENARIO_NAMES if args.scenarios == "all" else tuple(args.scenarios.split(","))
    overrides = json.dumps(json.loads(args.set), sort_keys=True)
    jobs = [(overrides, s, args.seed, e) for s in scenarios for e in range(a, b)]
    t0 = time.time()
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(_run, jobs, chunksize=1))
    wall = time.time() - t0
    print(f"hr-mpc overrides={overrides} seed={args.seed} episodes={a}..{b - 1}")
    rows = []
    for s in scenarios:
        rs = [r for r in results if r[0] == s]
        out = [r[2] for r in rs]
        n = len(rs)
        fb = np.concatenate([r[5] for r in rs])
        ms = np.concatenate([r[6] for r in rs])
        t_succ = [r[4] for r in rs if r[2] == "success"]
        hc = sum(1 for r in rs if r[3] == "human")
        oc = sum(1 for r in rs if r[3] == "obstacle")
        sr = 100.0 * out.count("success") / n
        print(
            f"{s:18s} SR {sr:5.1f}% (paper {PAPER_SR.get(s, '-')}%)  coll h/o {hc}/{oc}  "
            f"timeout {out.count('timeout')}  time {np.mean(t_succ) if t_succ else float('nan'):5.1f}s  "
            f"fallback {100 * fb.mean():.2f}%  ms med {np.median(ms):.2f} p99 {np.percentile(ms, 99):.1f}"
        )
        rows.append({"scenario": s, "episodes": [[r[1], r[2], r[3], r[4], float(r[5].mean())] for r in rs]})
    print(f"wall {wall:.0f} s for {len(jobs)} episodes ({args.workers} workers)")
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"overrides": json.loads(overrides), "seed": args.seed, "rows": rows, "wall_s": wall}, f)


if __name__ == "__main__":
    main()
