"""Offline decision quality of PENN checkpoints on held-out outcome-labelled decisions.

    lrmpc collect --labels outcome --episodes 6 --seed 12 --candidates-per-step 0 --max-samples 0 \\
        --scenarios free-unaware,obstacle-unaware --out data/outcome-heldout-s12.npz
    .venv/bin/python benchmarks/decision_quality.py data/outcome-heldout-s12.npz \\
        --checkpoint src/lrmpc/models/penn_outcome.pt --checkpoint OTHER.pt

The dataset must hold every candidate of every decision (``--candidates-per-step 0``). A decision is
a run of rows of one episode with the same robot and goal columns (the first six, which every
candidate of a decision shares). Per checkpoint and decision, the candidate a planner would take:

- ``filtered``: the checkpoint's filters and selection (lowest mixture mean among the candidates that
  pass both; when none passes, the filters' own fallback, the lowest worst-case CVaR; the planner's
  default heuristic fallback needs the observation, which the dataset does not keep);
- ``mean``: the lowest mixture mean, no filter.

Printed per rule: the mean regret (the taken candidate's label minus the decision's best label,
label units), the mean collision probability of the taken candidate (the share of its rollouts that
collided), and the share of decisions with a filter fallback. A checkpoint of an older feature
schema gets its own columns, the first ones of the dataset's (schema v4 is v5's prefix). Use a
training seed that no checkpoint was trained on (never 0).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # before numpy: see lrmpc.cli.main
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402

import numpy as np  # noqa: E402


def decisions(features: np.ndarray, groups: np.ndarray) -> list[tuple[int, int]]:
    """``(start, end)`` row ranges of the decisions (:func:`lrmpc.learning.dataset.decision_ids`)."""
    from lrmpc.learning.dataset import decision_ids

    ids = decision_ids(features, groups)
    starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
    return list(zip(starts, np.r_[starts[1:], len(features)]))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("data", help="outcome-labelled dataset with every candidate of every decision")
    p.add_argument("--checkpoint", action="append", required=True, help="PENN checkpoint (repeat it)")
    args = p.parse_args()

    from lrmpc.learning.dataset import load_dataset
    from lrmpc.planning.lr_mpc import load_risk_model
    from lrmpc.risk.filters import filter_candidates

    data = load_dataset(args.data)
    if "collision_prob" not in data.extra or data.groups is None:
        raise SystemExit(f"{args.data}: not an outcome-labelled dataset with groups (lrmpc collect --labels outcome)")
    x, y, prob = data.features, data.labels, data.extra["collision_prob"]
    spans = [(s, e) for s, e in decisions(x, data.groups) if e - s > 1]
    print(f"{args.data}: {len(spans)} decisions, {len(x)} candidates")
    print("| checkpoint | rule | regret | collision probability % | filter fallback % |")
    print("|---|---|---|---|---|")
    for path in args.checkpoint:
        model, header = load_risk_model(path)
        th, dim = header["thresholds"], header["feature_schema"]["dim"]
        regret = {"filtered": [], "mean": []}
        coll = {"filtered": [], "mean": []}
        fallbacks = 0
        for s, e in spans:
            mu, var = model.predict(x[s:e, :dim])
            f = filter_candidates(mu, var, th["jrd"], th["cvar_eps"], th["cvar"], "mean")
            fallbacks += bool(f.fallback)
            best = y[s:e].min()
            for rule, c in (("filtered", f.choice), ("mean", int(np.argmin(mu.mean(axis=0))))):
                regret[rule].append(y[s + c] - best)
                coll[rule].append(prob[s + c])
        for rule in ("filtered", "mean"):
            fb = f"{100 * fallbacks / len(spans):.1f}" if rule == "filtered" else ""
            print(f"| {path} | {rule} | {np.mean(regret[rule]):.2f} | {100 * np.mean(coll[rule]):.1f} | {fb} |")
    best = [prob[s + int(np.argmin(y[s:e]))] for s, e in spans]
    print(f"the decisions' best candidates: collision probability {100 * np.mean(best):.2f} %")


if __name__ == "__main__":
    main()
