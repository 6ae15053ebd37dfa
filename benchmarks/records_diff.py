"""How many episode records of two runs are identical, per method (decision-time fields aside).

Pairs the records of ``A`` and ``B`` (``episodes.jsonl`` or the exported ``episodes.jsonl.gz``) by
(method, scenario, seed, episode) and compares the fields both have, except the wall-time ones
(:data:`lrmpc.eval.metrics.TIMING_FIELDS`). Prints per method: paired, identical, different, and
the episodes whose outcome changed. E.g. the committed results against those of an earlier commit::

    git show e9ce03c:docs/results/benchmark/episodes.jsonl.gz > /tmp/old.jsonl.gz
    python benchmarks/records_diff.py /tmp/old.jsonl.gz docs/results/benchmark/episodes.jsonl.gz
"""

from __future__ import annotations

import argparse
import math

from lrmpc.eval.metrics import TIMING_FIELDS
from lrmpc.eval.records import read_records, record_key


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    return a == b


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("a")
    p.add_argument("b")
    args = p.parse_args(argv)
    old = {record_key(r): r for r in read_records(args.a)[0]}
    rows: dict[str, list[int]] = {}
    changed: dict[str, list[str]] = {}
    for r in read_records(args.b)[0]:
        o = old.get(record_key(r))
        if o is None:
            continue
        fields = (set(r) & set(o)) - set(TIMING_FIELDS)
        row = rows.setdefault(r["method"], [0, 0])
        row[0 if all(_same(r[f], o[f]) for f in fields) else 1] += 1
        if r["outcome"] != o["outcome"]:
            changed.setdefault(r["method"], []).append(
                f"{r['scenario']}/{r['episode']}: {o['outcome']} -> {r['outcome']}"
            )
    print("| method | paired | identical | different | outcome changed |")
    print("|---|---|---|---|---|")
    for m, (same, diff) in sorted(rows.items()):
        print(f"| {m} | {same + diff} | {same} | {diff} | {len(changed.get(m, []))} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
