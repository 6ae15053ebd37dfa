"""How often LR-MPC's waypoint is the one HR-MPC's heuristic would pick, on the states LR-MPC visits.

    .venv/bin/python benchmarks/lr_mpc_agreement.py --seed 7 --scenario obstacle-unaware --episodes 6

LR-MPC (shipped PENN, or ``--checkpoint``) drives; at every decision the heuristic risk of Sec. III.A
(:func:`lrmpc.risk.heuristic.heuristic_risk`) scores the same candidates on the same
observation. Prints per episode and overall: the share of decisions where LR-MPC chose the
heuristic's minimum, the mean heuristic regret of its choice (risk units; capped at 50, the
collision label), the mean distance of the chosen and of the heuristic's candidate, and the outcome.
A training seed by default (never 0: the evaluation seed).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # before numpy: see lrmpc.cli.main
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402

import numpy as np  # noqa: E402


class Scored:
    """LR-MPC that also records, per decision, its choice against the heuristic's on the same observation."""

    def __init__(self, planner):
        self.planner, self.rows = planner, []

    def reset(self, *, seed=None):
        self.planner.reset(seed=seed)

    def act(self, obs, *, explain=False):
        from lrmpc.risk.heuristic import heuristic_risk

        action = self.planner.act(obs, explain=True)
        ex, r = action.explanation, obs.robot
        cands = ex["candidates"]
        total = heuristic_risk(
            self.planner.config.risk, r.position, r.radius, cands, ex["guide_waypoint"], obs.humans, obs.obstacles
        ).total
        chosen, best = ex["chosen_index"], int(np.argmin(total))
        dist = np.linalg.norm(cands - r.position, axis=1)
        self.rows.append((chosen == best, min(total[chosen] - total[best], 50.0), dist[chosen], dist[best]))
        return action


def main(argv=None):
    from lrmpc.eval.episode import run_episode
    from lrmpc.planning.lr_mpc import LRMPCPlanner
    from lrmpc.sim.scenario import load_scenario

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--scenario", default="obstacle-unaware")
    ap.add_argument("--episodes", type=int, default=6)
    ap.add_argument("--checkpoint", default=None)
    args = ap.parse_args(argv)
    if args.seed == 0:
        ap.error("seed 0 is the evaluation seed; use a training seed")
    scored = Scored(LRMPCPlanner.from_overrides(checkpoint=args.checkpoint))
    print(f"{'episode':>7} {'outcome':>10} {'same %':>7} {'regret':>7} {'d chosen':>8} {'d heur':>7}")
    for ep in range(args.episodes):
        start = len(scored.rows)
        trace = run_episode(scored, load_scenario(args.scenario), seed=args.seed, episode=ep, guard=False)
        a = np.array(scored.rows[start:], float)
        print(
            f"{ep:7d} {trace.outcome:>10} {100 * a[:, 0].mean():7.1f} {a[:, 1].mean():7.2f} {a[:, 2].mean():8.2f} {a[:, 3].mean():7.2f}"
        )
    a = np.array(scored.rows, float)
    print(
        f"all {len(a)} decisions: same {100 * a[:, 0].mean():.1f} %, mean regret {a[:, 1].mean():.2f}, "
        f"chosen {a[:, 2].mean():.2f} m vs heuristic {a[:, 3].mean():.2f} m"
    )


if __name__ == "__main__":
    main()
