"""The real-crowds table of ``docs/real-crowds.md`` from a benchmark run directory.

    .venv/bin/lrmpc benchmark --methods orca,sf,attn-rnn,hr-mpc,mppi,lr-mpc-paper,lr-mpc,oracle \\
        --scenarios docs/scenarios/eth-ucy-biwi_eth.yaml,...,docs/scenarios/eth-ucy-students001.yaml \\
        --episodes 100 --seed 0 --workers 2 --out runs/real-crowds
    .venv/bin/python benchmarks/real_crowds_table.py runs/real-crowds
    .venv/bin/python benchmarks/real_crowds_table.py runs/real-s2 runs/real-s3 --methods hr-mpc,lr-mpc   # pooled

One row per (scene, method): SR, collision and timeout rates with 95 % Wilson intervals, the share
of episodes that ended in an unwarned collision (with a pedestrian who popped in, ``collision_unwarned``),
the cell's pop-ins (pedestrians first sensed after the first step more than max(1 m, the distance closed that step) inside the sensing
range, ``pop_ins``: 0 with ``crowd.replay.entry: walk-in``; "-" for records without the field), the mean
time to goal of the successful episodes, the intimate and personal zone entry / time ratios
(:mod:`lrmpc.eval.metrics`), and the headroom ``oracle SR - method SR`` (points) when the privileged
``oracle`` ran. Every number comes from :func:`lrmpc.eval.aggregate.summarize` (the report's own).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lrmpc.eval.aggregate import summarize
from lrmpc.eval.report import MISSING, _with_ci, read_episodes
from lrmpc.planning.registry import privileged_methods


def _pct(row: dict, name: str) -> str:
    text = _with_ci(row, name, 0, 100.0)
    return "-" if text == MISSING else text


def _num(v, digits: int = 2) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def table(rows: list[dict]) -> list[str]:
    """Markdown lines of the table (rows of :func:`summarize`)."""
    head = [
        "Scene",
        "Method",
        "N",
        "SR % [95 %]",
        "Coll. % [95 %]",
        "unwarned coll. %",
        "pop-ins",
        "Timeout % [95 %]",
        "T_succ s",
        "intimate entry / time",
        "personal entry / time",
        "oracle - SR (pts)",
    ]
    out = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for scene in dict.fromkeys(r["scenario"] for r in rows):
        cell = [r for r in rows if r["scenario"] == scene]
        oracle = next((r for r in cell if r["method"] in privileged_methods()), None)
        for r in cell:
            privileged = r["method"] in privileged_methods()
            headroom = "" if oracle is None or privileged else f"{100 * (oracle['sr'] - r['sr']):+.0f}"
            out.append(
                "| "
                + " | ".join(
                    [
                        scene,
                        r["method"] + (" (privileged)" if privileged else ""),
                        str(r["n_episodes"]),
                        _pct(r, "sr"),
                        _pct(r, "collision_rate"),
                        _num(
                            None if r.get("collision_unwarned_mean") is None else 100 * r["collision_unwarned_mean"], 0
                        ),
                        _num(r.get("pop_ins"), 0),
                        _pct(r, "timeout_rate"),
                        _num(r.get("time_succ_mean"), 1),
                        f"{_num(r.get('zone_intimate_entry_ratio'), 3)} / {_num(r.get('zone_intimate_time_ratio'), 3)}",
                        f"{_num(r.get('zone_personal_entry_ratio'), 3)} / {_num(r.get('zone_personal_time_ratio'), 3)}",
                        headroom,
                    ]
                )
                + " |"
            )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", type=Path, nargs="+", help="benchmark run directories (with episodes.jsonl), pooled")
    ap.add_argument("--methods", default=None, help="comma-separated methods to keep (default: all)")
    args = ap.parse_args()
    keep = None if args.methods is None else set(args.methods.split(","))
    records = [
        r for run in args.runs for r in read_episodes(run / "episodes.jsonl") if keep is None or r["method"] in keep
    ]
    print("\n".join(table(summarize(records))))


if __name__ == "__main__":
    main()
