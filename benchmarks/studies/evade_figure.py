"""One episode of the flagship with the paper's MPC fallback chain and with the evasive step, side by
side at a few time points (the figure of docs/studies/evade.md).

    python benchmarks/studies/evade_figure.py --scenario docs/scenarios/eth-ucy-students001.yaml \
        --seed 7 --episode 11 --times 4,6,8 --out docs/studies/evade/students001-seed7-ep11.png

Both rows are ``lr-mpc`` without its MPC stage cost (``mpc.q_stage = 0``, the study's reference,
chosen before it); the first with ``mpc.fallback_chain = (shifted, relaxed, brake)`` (the library's
default chain, the flagship's before the evasive step), the second with the shipped chain.
"""

from __future__ import annotations

import argparse

from lrmpc.eval.episode import run_episode
from lrmpc.eval.render import compare_figure
from lrmpc.planning.registry import make_planner
from lrmpc.sim.scenario import load_scenario

CHAINS = {
    "shifted, relaxed, brake": ("shifted", "relaxed", "brake"),
    "shifted, evade": ("shifted", "evade"),
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", required=True, help="scenario name or .yaml/.json file")
    ap.add_argument("--seed", type=int, default=7, help="a training seed (default 7)")
    ap.add_argument("--episode", type=int, default=0)
    ap.add_argument("--times", default=None, help="comma-separated time points in s (default: three)")
    ap.add_argument("--out", required=True, help="the PNG to write")
    args = ap.parse_args(argv)
    scenario = load_scenario(args.scenario)
    traces = {}
    for label, chain in CHAINS.items():
        tr = run_episode(
            make_planner("lr-mpc", mpc={"fallback_chain": chain, "q_stage": 0.0}),
            scenario,
            seed=args.seed,
            episode=args.episode,
        )
        print(f"{label}: {tr.outcome} after {tr.time_s:.2f} s")
        traces[label] = tr
    times = [float(t) for t in args.times.split(",")] if args.times else None
    print(f"wrote {compare_figure(traces, args.out, times)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
