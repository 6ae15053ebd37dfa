"""``lrmpc report DIR [--paper]``: write ``summary.csv``, ``report.md`` and the zone figures of a benchmark run."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("report", help="write summary.csv, report.md and zone figures of a benchmark run directory")
    p.add_argument("dir", type=Path, help="run directory holding episodes.jsonl (and config.json)")
    p.add_argument("--paper", action="store_true", help="show the paper's Tables I-IV values next to ours")
    p.set_defaults(run=run)


def run(args) -> int:
    from lrmpc.eval.report import write_report

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        written = write_report(args.dir, paper=args.paper)
    for w in caught:
        print(f"lrmpc report: warning: {w.message}", file=sys.stderr)
    for path in written:
        print(path)
    return 0
