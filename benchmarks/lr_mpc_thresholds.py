"""Choose LR-MPC's filter thresholds in closed loop on a *training* seed (never the evaluation seed 0).

    .venv/bin/python benchmarks/lr_mpc_thresholds.py --checkpoint runs/lr/penn.pt --seed 2 --episodes 10 \
        --grid '[{}, {"jrd_threshold": 0.5}, {"cvar_threshold": 40}, {"filters": "none"}]' --workers 2

Each grid entry is a set of ``lr-mpc`` overrides (``{}`` = the checkpoint's own thresholds, which
``lrmpc train-risk`` chose on its validation split); ``hr-mpc`` runs as the reference. Episodes go
through the benchmark's ``run_one`` and the executors module. Prints per setting and scenario: SR,
collisions, mean intimate- and personal-zone entry ratios (entered humans / humans), the fallback
rate and the mean SR. ``--write K`` stores grid entry ``K``'s thresholds in the checkpoint header
(weights unchanged, previous values kept under ``previous``).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # before numpy: see lrmpc.cli.main
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402


def main(argv=None) -> int:
    from lrmpc.eval.executors import make_executor
    from lrmpc.eval.runner import run_one
    from lrmpc.pipelines.collect import check_training_seed
    from lrmpc.sim.scenario import SCENARIO_NAMES, builtin_scenario

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--grid", default="[{}]", help="JSON list of lr-mpc override dicts")
    ap.add_argument("--no-reference", action="store_true", help="skip hr-mpc")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--write", type=int, default=None, help="store grid entry K's thresholds in the checkpoint")
    args = ap.parse_args(argv)
    check_training_seed(args.seed)
    grid = json.loads(args.grid)
    settings = ([("hr-mpc", {})] if not args.no_reference else []) + [
        ("lr-mpc", {"checkpoint": args.checkpoint, **g}) for g in grid
    ]
    scen = [builtin_scenario(s) for s in SCENARIO_NAMES]
    tasks = [(m, sc, args.seed, e, None, None, o) for m, o in settings for sc in scen for e in range(args.episodes)]
    t0 = time.time()
    recs = {}
    with make_executor("local", workers=args.workers) as ex:
        for i, r in ex.imap_unordered(run_one, tasks):
            recs[i] = r
    print(f"seed {args.seed}, {args.episodes} episodes per scenario, {time.time() - t0:.0f} s")
    head = "setting".ljust(58) + "".join(s[:16].rjust(18) for s in SCENARIO_NAMES) + "  mean SR  int.  pers.  fb%"
    print(head)
    for k, (m, o) in enumerate(settings):
        rows = [recs[i] for i, t in enumerate(tasks) if t[0] == m and t[6] == o]
        cells, srs = [], []
        for sc in SCENARIO_NAMES:
            rs = [r for r in rows if r["scenario"] == sc]
            sr = 100 * np.mean([r["outcome"] == "success" for r in rs])
            col = sum(r["outcome"] == "collision" for r in rs)
            srs.append(sr)
            cells.append(f"{sr:5.0f} (c{col})".rjust(18))
        ok = [r for r in rows if r["outcome"] != "error"]
        nh = np.array([max(r["n_humans"], 1) for r in ok], float)
        intimate = np.mean([r["zone_intimate_entered"] for r in ok] / nh)
        personal = np.mean([r["zone_personal_entered"] for r in ok] / nh)
        fb = 100 * sum(r["n_fallbacks"] for r in ok) / max(1, sum(r["n_steps"] for r in ok))
        label = f"[{k - (0 if args.no_reference else 1)}] {m} {json.dumps({a: b for a, b in o.items() if a != 'checkpoint'})}"
        print(
            label[:58].ljust(58) + "".join(cells) + f"  {np.mean(srs):7.1f} {intimate:5.3f} {personal:5.3f} {fb:5.1f}"
        )
        errors = [r for r in rows if r["outcome"] == "error"]
        if errors:
            print(f"    {len(errors)} error(s), first: {errors[0].get('error')}")
    if args.write is not None:
        from lrmpc.learning.thresholds import set_thresholds
        from lrmpc.planning.registry import make_planner

        p = make_planner("lr-mpc", checkpoint=args.checkpoint, **grid[args.write])
        note = (
            f"closed loop on training seed {args.seed} ({args.episodes} episodes x 4 scenarios), "
            f"benchmarks/lr_mpc_thresholds.py grid entry {json.dumps(grid[args.write])}"
        )
        set_thresholds(args.checkpoint, p.jrd_threshold, p.cvar_eps, p.cvar_threshold, note)
        print(
            f"wrote thresholds jrd={p.jrd_threshold:.4g} eps={p.cvar_eps:g} cvar={p.cvar_threshold:.4g} to {args.checkpoint}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
