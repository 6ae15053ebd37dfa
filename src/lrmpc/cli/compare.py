"""``lrmpc compare RUN[,RUN...][:METHOD] RUN[,RUN...][:METHOD]``: two methods paired on the same
episodes (:mod:`lrmpc.eval.paired`, keyed by scenario, seed and episode): success rates with the
exact McNemar test, zone entry ratios over all episodes and over the episodes both solved. Several
comma-separated run directories on one side are pooled (e.g. one run per training seed)."""

from __future__ import annotations

from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser(
        "compare",
        help="compare two methods paired on the same episodes (McNemar test, zone ratios)",
        description="Pair two benchmark runs (or two methods of one run) episode by episode and print, per "
        "scenario, both success rates, the episodes only one solved with the exact McNemar p-value, and the "
        "intimate/personal zone entry ratios over all episodes and over the episodes both solved.",
    )
    p.add_argument(
        "a",
        metavar="RUN[,RUN...][:METHOD]",
        help="run directory holding episodes.jsonl (several, comma-separated, are pooled), and the method in it",
    )
    p.add_argument("b", metavar="RUN[,RUN...][:METHOD]", help="the second side (may be the same runs, another method)")
    p.set_defaults(run=run)


def _side(spec: str) -> tuple[Path, str | None]:
    path, sep, method = spec.rpartition(":")
    if sep and path and method and not any(c in method for c in "/\\"):
        return Path(path), method
    return Path(spec), None


def _load(spec: str):
    from lrmpc.cli.common import CliError
    from lrmpc.eval.records import read_records

    runs, method = _side(spec)
    records = []
    for run_dir in [Path(p) for p in str(runs).split(",") if p]:
        path = next((p for p in (run_dir / "episodes.jsonl", run_dir / "episodes.jsonl.gz") if p.is_file()), None)
        if path is None:
            raise CliError(f"{run_dir} has no episodes.jsonl (give a run directory of lrmpc benchmark)")
        records += read_records(path)[0]
    methods = list(dict.fromkeys(r["method"] for r in records))
    if method is None:
        if len(methods) != 1:
            raise CliError(f"{runs} holds methods {', '.join(methods)}: name one as {runs}:METHOD")
        method = methods[0]
    elif method not in methods:
        raise CliError(f"{runs} has no episodes of method {method!r} (it has {', '.join(methods) or 'none'})")
    return records, method, f"{method} ({runs})"


def run(args) -> int:
    from lrmpc.eval.paired import format_rows, paired_rows

    ra, ma, na = _load(args.a)
    rb, mb, nb = _load(args.b)
    print(format_rows(paired_rows(ra, ma, rb, mb), na, nb))
    return 0
