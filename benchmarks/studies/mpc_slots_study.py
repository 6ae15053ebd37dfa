"""How many human slots the DCBF-MPC needs: ``hr-mpc`` with K slots, outcomes and latency per K.

    .venv/bin/python benchmarks/studies/mpc_slots_study.py --slots 8,12,16,30 --seed 5 --episodes 40

Runs ``hr-mpc`` with ``mpc.n_human_slots = K`` for each K on the same episodes (TRAINING seed:
never 0, the evaluation seed) of the four paper scenarios, in this one process (one core), through
the benchmark runner's :func:`~lrmpc.eval.runner.run_one` with method overrides. Per K (pooled over
the scenarios, then per scenario): SR, collision rate (Wilson 95% intervals), mean time of the
successes, mean minimum surface distance, intimate / personal zone entries per human (bootstrap
95% intervals), the fallback share of decisions; then the *paired* comparison with the largest K
on the same episodes: SR and collision differences with paired-bootstrap 95% intervals and the
exact McNemar p-value of the success discordance. Finally the decision latency at 30 visible
humans per K (``benchmarks/hr_mpc_latency.py``'s recorded sequences, replayed for every K) with the
fallback share of those decisions (a worst case: every human inside the sensing range) and its
difference from the largest K, with a bootstrap interval over the recorded sequences (the fallbacks
do not depend on timing; the latencies do). ``--episodes 0`` runs only this part.
``--set`` adds MPC overrides to every K (e.g. ``'{"slot_priority": "distance"}'``).
"""

from __future__ import annotations

import os

for _var in (
    "OPENBLAS_NUM_THREADS",
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
):  # before numpy: see lrmpc.cli.main
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

BOOT = 2000


def _boot_mean(x, rng):
    """95 % percentile-bootstrap interval of the mean (the library's :func:`lrmpc.eval.aggregate.bootstrap_ci`)."""
    from lrmpc.eval.aggregate import bootstrap_ci

    low, high = bootstrap_ci(x, n_resamples=BOOT)
    return (float("nan"), float("nan")) if low is None else (low, high)


def summary(recs, rng):
    from lrmpc.eval.aggregate import wilson_interval

    n = len(recs)
    succ = [r for r in recs if r["outcome"] == "success"]
    coll = sum(r["outcome"] == "collision" for r in recs)
    humans = np.array([r["n_humans"] for r in recs], float)
    md = [r["min_distance_m"] for r in recs if r["min_distance_m"] is not None]
    out = {
        "n": n,
        "sr": len(succ) / n,
        "sr_ci": wilson_interval(len(succ), n),
        "coll": coll / n,
        "coll_ci": wilson_interval(coll, n),
        "time": float(np.mean([r["time_s"] for r in succ])) if succ else float("nan"),
        "time_ci": _boot_mean([r["time_s"] for r in succ], rng),
        "min_dist": float(np.mean(md)) if md else float("nan"),
        "min_dist_ci": _boot_mean(md, rng),
        "fallback": float(sum(r["n_fallbacks"] for r in recs) / max(1, sum(r["n_steps"] for r in recs))),
    }
    for z in ("intimate", "personal"):
        per_human = np.array([r[f"zone_{z}_entered"] for r in recs], float)
        # ratio of sums (the paper's zone entry ratio); interval by resampling episodes
        idx = rng.integers(0, n, (BOOT, n))
        boots = per_human[idx].sum(1) / np.maximum(humans[idx].sum(1), 1)
        out[z] = float(per_human.sum() / max(humans.sum(), 1))
        out[f"{z}_ci"] = tuple(float(v) for v in np.quantile(boots, [0.025, 0.975]))
    return out


def paired(recs, ref, rng):
    """Paired differences ``recs - ref`` (same keys) of success and collision, and McNemar's p."""
    from lrmpc.eval.paired import mcnemar_exact

    key = {(r["scenario"], r["episode"]): r for r in ref}
    pairs = [(r, key[(r["scenario"], r["episode"])]) for r in recs if (r["scenario"], r["episode"]) in key]
    s = np.array(
        [[a["outcome"] == "success", b["outcome"] == "success"] for a, b in pairs],
        float,
    )
    c = np.array(
        [[a["outcome"] == "collision", b["outcome"] == "collision"] for a, b in pairs],
        float,
    )
    d_s, d_c = s[:, 0] - s[:, 1], c[:, 0] - c[:, 1]
    same = sum(a["outcome"] == b["outcome"] for a, b in pairs)
    return {
        "n": len(pairs),
        "same_outcome": same,
        "d_sr": float(d_s.mean()),
        "d_sr_ci": _boot_mean(d_s, rng),
        "d_coll": float(d_c.mean()),
        "d_coll_ci": _boot_mean(d_c, rng),
        "mcnemar_p": mcnemar_exact(int((d_s > 0).sum()), int((d_s < 0).sum())),
    }


def latency(k, mpc_set, steps, runs, seqs):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: hr_mpc_latency
    from hr_mpc_latency import replay

    from lrmpc.planning.hr_mpc import HRMPCPlanner

    planner = HRMPCPlanner.from_overrides(mpc={**mpc_set, "n_human_slots": k})
    planner._controller_for(seqs[0][0].dt)  # built before timing
    parts = [replay(planner, seq) for seq in seqs]
    ms, _, fb, br = (np.concatenate(x) for x in zip(*parts))
    return {
        "median": float(np.median(ms)),
        "p95": float(np.percentile(ms, 95)),
        "p99": float(np.percentile(ms, 99)),
        "max": float(ms.max()),
        "fallback": float(fb.mean()),
        "brake": float(br.mean()),
        "fallback_per_run": [float(x[2].mean()) for x in parts],
    }


def _ci(ci, scale=100.0, fmt="{:.0f}"):
    return "[" + fmt.format(scale * ci[0]) + ", " + fmt.format(scale * ci[1]) + "]"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--slots",
        default="8,12,16,30",
        help="comma-separated K; the largest is the reference",
    )
    ap.add_argument("--seed", type=int, default=5, help="a TRAINING seed (0 is the evaluation seed)")
    ap.add_argument(
        "--episodes",
        type=int,
        default=40,
        help="episodes per scenario (0: latency part only)",
    )
    ap.add_argument("--scenarios", default="all")
    ap.add_argument("--set", default="{}", help="JSON MPC overrides added for every K")
    ap.add_argument(
        "--latency-steps",
        type=int,
        default=200,
        help="decisions per latency run (0: skip)",
    )
    ap.add_argument("--latency-runs", type=int, default=3)
    ap.add_argument(
        "--latency-humans",
        type=int,
        default=30,
        help="visible humans of the latency sequences",
    )
    ap.add_argument(
        "--out",
        default=None,
        help="write all episode records and summaries (JSON) here",
    )
    args = ap.parse_args(argv)
    if args.seed == 0:
        ap.error("seed 0 is the evaluation seed: study on a training seed")

    from lrmpc.eval.runner import run_one
    from lrmpc.sim.scenario import SCENARIO_NAMES, load_scenario

    ks = sorted({int(x) for x in args.slots.split(",")})
    mpc_set = json.loads(args.set)
    names = SCENARIO_NAMES if args.scenarios == "all" else tuple(args.scenarios.split(","))
    scenarios = [load_scenario(n) for n in names]
    records: dict[int, list[dict]] = {}
    t0 = time.time()
    for k in ks:
        over = {"mpc": {**mpc_set, "n_human_slots": k}}
        recs = []
        for sc in scenarios:
            for e in range(args.episodes):
                r = run_one("hr-mpc", sc, args.seed, e, overrides=over)
                if r["outcome"] == "error":
                    raise RuntimeError(f"K={k} {sc.name} episode {e}: {r['error']}")
                recs.append(r)
        records[k] = recs
        print(
            f"# K={k}: {len(recs)} episodes, {time.time() - t0:.0f} s so far",
            file=sys.stderr,
            flush=True,
        )
    wall = time.time() - t0

    rng = np.random.default_rng(0)
    summaries, comparisons = {}, {}
    if args.episodes > 0:
        summaries, comparisons = report(ks, names, records, args, mpc_set, wall, rng)
    lat = {}
    if args.latency_steps > 0:
        lat = latency_report(ks, mpc_set, args, rng)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(
                {
                    "args": vars(args),
                    "records": {str(k): v for k, v in records.items()},
                    "summaries": summaries,
                    "paired": {str(k): v for k, v in comparisons.items()},
                    "latency": {str(k): v for k, v in lat.items()},
                    "wall_s": wall,
                },
                f,
                default=float,
            )


def report(ks, names, records, args, mpc_set, wall, rng):
    ref = records[ks[-1]]
    print(
        f"hr-mpc, mpc overrides {json.dumps(mpc_set)}, seed {args.seed}, {args.episodes} episodes x "
        f"{len(names)} scenarios per K ({wall:.0f} s); intervals 95%"
    )
    head = (
        f"{'K':>3} {'scenario':16} {'SR %':>4} {'[CI]':10} {'coll %':>6} {'[CI]':9} {'time s':>6} {'[CI]':13} "
        f"{'min d m':>7} {'[CI]':12} {'intim/h %':>9} {'[CI]':9} {'pers/h %':>8} {'[CI]':9} {'fb %':>5}"
    )
    print(head)
    summaries = {}
    for k in ks:
        for sc in ("all",) + tuple(names):
            recs = records[k] if sc == "all" else [r for r in records[k] if r["scenario"] == sc]
            s = summary(recs, rng)
            summaries[f"{k}/{sc}"] = s
            print(
                f"{k:3d} {sc:16} {100 * s['sr']:4.0f} {_ci(s['sr_ci']):10} {100 * s['coll']:6.1f} {_ci(s['coll_ci']):9} "
                f"{s['time']:6.1f} {_ci(s['time_ci'], 1, '{:.1f}'):13} {s['min_dist']:7.2f} "
                f"{_ci(s['min_dist_ci'], 1, '{:.2f}'):12} {100 * s['intimate']:9.1f} {_ci(s['intimate_ci']):9} "
                f"{100 * s['personal']:8.1f} {_ci(s['personal_ci']):9} {100 * s['fallback']:5.1f}"
            )
    print(f"\npaired with K={ks[-1]} on the same episodes (all scenarios):")
    print(f"{'K':>3} {'same outcome':>12} {'dSR pts':>7} {'[CI]':11} {'dColl pts':>9} {'[CI]':11} {'McNemar p':>9}")
    comparisons = {}
    for k in ks[:-1]:
        d = paired(records[k], ref, rng)
        comparisons[k] = d
        print(
            f"{k:3d} {d['same_outcome']:5d}/{d['n']:<6d} {100 * d['d_sr']:7.1f} {_ci(d['d_sr_ci'], 100, '{:+.1f}'):11} "
            f"{100 * d['d_coll']:9.1f} {_ci(d['d_coll_ci'], 100, '{:+.1f}'):11} {d['mcnemar_p']:9.3f}"
        )
    return summaries, comparisons


def latency_report(ks, mpc_set, args, rng):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: hr_mpc_latency
    from hr_mpc_latency import record

    from lrmpc.planning.hr_mpc import HRMPCPlanner

    n, steps, runs = args.latency_humans, args.latency_steps, args.latency_runs
    driver = HRMPCPlanner.from_overrides(mpc={**mpc_set, "n_human_slots": ks[-1]})
    seqs = [record(n, steps, 100 * n + i, driver) for i in range(runs)]
    print(f"\nHR-MPC decision latency at {n} visible humans ({runs} x {steps} decisions, robot driven by K={ks[-1]}):")
    print(
        f"{'K':>3} {'median':>7} {'p95':>7} {'p99':>7} {'max ms':>7} {'fallback %':>10} {'brake %':>7} {'d fb pts vs K=' + str(ks[-1]):>16}"
    )
    lat = {k: latency(k, mpc_set, steps, runs, seqs) for k in ks}
    ref = np.array(lat[ks[-1]]["fallback_per_run"])
    for k in ks:
        m = lat[k]
        d = np.array(m["fallback_per_run"]) - ref
        m["d_fallback"], m["d_fallback_ci"] = float(d.mean()), _boot_mean(d, rng)
        print(
            f"{k:3d} {m['median']:7.2f} {m['p95']:7.2f} {m['p99']:7.2f} {m['max']:7.2f} {100 * m['fallback']:10.1f} "
            f"{100 * m['brake']:7.1f} {100 * d.mean():+6.1f} {_ci(m['d_fallback_ci'], 100, '{:+.1f}'):>9}"
        )
    return lat


if __name__ == "__main__":
    main()
