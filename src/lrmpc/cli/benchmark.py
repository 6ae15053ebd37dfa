"""``lrmpc benchmark``: run methods x scenarios x episodes in parallel, resumably, then write the report.

Everything is validated before anything is written. Records go to ``OUT/episodes.jsonl`` as each
episode finishes; ``OUT/config.json`` holds the resolved configuration; ``--resume`` continues a
killed run. ``--backend ray`` runs each episode as a Ray task on a cluster (``--address``, see
``docs/ray.md``) and writes exactly the same files. See :mod:`lrmpc.eval.runner` and
:mod:`lrmpc.eval.executors`.

Reliability options (:mod:`lrmpc.sim.faults`, :mod:`lrmpc.planning.guard`): ``--obs-noise SIGMA``
(``0.05`` or ``5%``: a fraction of each human's range and speed; ``0.1m``: absolute metres and m/s),
``--dropout P`` (missed detections), ``--latency-steps K`` (stale observations), ``--glitch P``
(NaN sensor glitches) and ``--decision-budget-ms B`` (flag slower decisions). They go into
``config.json`` and every record, and ``--resume`` checks them.
"""

from __future__ import annotations

import sys
from pathlib import Path

from lrmpc.cli.common import (
    CliError,
    add_artefact_arguments,
    add_backend_arguments,
    add_set_argument,
    backend_options,
    method_overrides,
    stderr_progress,
)


def add_parser(sub) -> None:
    p = sub.add_parser(
        "benchmark",
        help="run methods on scenarios (parallel, resumable) and write a report",
        description="Run every (method, scenario, episode) once, in parallel worker processes; "
        "each finished episode is saved at once, so a killed run can be --resume'd.",
    )
    from lrmpc.planning.registry import listed_methods

    names = ", ".join(listed_methods())
    p.add_argument(
        "--methods",
        default="orca,sf",
        help=f"comma-separated method names ({names}; research variants: docs/methods.md; default: orca,sf)",
    )
    p.add_argument(
        "--scenarios",
        default="all",
        help="comma-separated scenario names or .yaml/.json files, or 'all' for the paper's four (default: all)",
    )
    p.add_argument("--episodes", type=int, default=100, help="episodes per method and scenario (default 100)")
    p.add_argument("--seed", type=int, default=0, help="base seed; episode i uses (seed, i) (default 0)")
    add_fault_arguments(p)
    add_backend_arguments(p)
    p.add_argument("--out", type=Path, default=Path("runs/bench"), help="run directory (default runs/bench)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out: run only missing episodes")
    p.add_argument("--paper", action="store_true", help="show the paper's numbers next to ours in the report")
    add_artefact_arguments(p)
    p.add_argument(
        "--mcap-episodes",
        type=int,
        default=0,
        metavar="K",
        help="after the run, record episodes 0..K-1 of each method and scenario as OUT/recordings/METHOD/SCENARIO/"
        "episode-K.mcap (re-run with explanations; default 0: none)",
    )
    add_set_argument(p)
    p.set_defaults(run=run)


def add_fault_arguments(parser) -> None:
    """``--obs-noise``, ``--dropout``, ``--latency-steps``, ``--glitch``, ``--decision-budget-ms``; read back
    with :func:`fault_options` (validated there, so a bad value is one clear error line)."""
    g = parser.add_argument_group("observation faults and decision budget")
    g.add_argument(
        "--obs-noise",
        default="0",
        metavar="SIGMA",
        help="Gaussian noise on observed human positions and velocities: 0.05 or 5%% = a fraction of each "
        "human's range (positions) and speed (velocities), the paper's 5%%; 0.1m = absolute 0.1 m and 0.1 m/s "
        "(default 0: none)",
    )
    g.add_argument(
        "--dropout", type=float, default=0.0, metavar="P", help="probability that a sensed human is missed (0)"
    )
    g.add_argument(
        "--latency-steps",
        type=int,
        default=0,
        metavar="K",
        help="planners see the humans sensed K steps earlier (stale observations; default 0)",
    )
    g.add_argument(
        "--glitch", type=float, default=0.0, metavar="P", help="probability per step of a NaN in the observation (0)"
    )
    g.add_argument(
        "--decision-budget-ms",
        type=float,
        default=None,
        metavar="B",
        help="per-decision time budget: slower decisions are counted (n_over_budget); planners with an "
        "early-termination hook get it (default: none)",
    )


def fault_options(args) -> dict:
    """Keyword arguments ``faults`` and ``decision_budget_ms`` for :func:`lrmpc.eval.runner.plan_benchmark`."""
    from lrmpc.sim.faults import ObservationFaults, parse_noise

    sigma, mode = parse_noise(args.obs_noise)
    faults = ObservationFaults(
        noise_sigma=sigma, noise_mode=mode, dropout=args.dropout, latency_steps=args.latency_steps, glitch=args.glitch
    )
    return {"faults": faults, "decision_budget_ms": args.decision_budget_ms}


def run(args) -> int:
    from lrmpc.eval.records import EPISODES_FILE
    from lrmpc.eval.runner import BenchmarkAborted, plan_benchmark, prepare_run, run_benchmark

    plan = plan_benchmark(
        args.methods,
        args.scenarios,
        seed=args.seed,
        episodes=args.episodes,
        method_overrides=method_overrides(args),
        **backend_options(args),
        **fault_options(args),
    )
    if args.mcap_episodes < 0:
        raise ValueError(f"--mcap-episodes must be >= 0, got {args.mcap_episodes}")
    if args.mcap_episodes:
        from lrmpc.eval.recording import require_mcap

        require_mcap()
    if args.resume and not args.out.is_dir():
        raise CliError(f"--resume: {args.out} does not exist, so there is no run to continue; leave out --resume")
    existing, truncated, _ = prepare_run(plan, args.out, resume=args.resume)  # every check before the first write
    if args.resume:
        print(_resume_note(plan, args.out, existing, truncated), file=sys.stderr)

    progress = _Progress(plan)
    try:
        with progress:
            result = run_benchmark(
                plan, args.out, resume=args.resume, on_start=progress.start, on_record=progress.advance
            )
    except BenchmarkAborted as exc:
        print(f"lrmpc benchmark: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:  # e.g. disk full while appending: what was finished is kept
        episodes = args.out / EPISODES_FILE
        kept = "; finished episodes are kept, continue with --resume" if episodes.is_file() else ""
        print(f"lrmpc benchmark: error: {exc}{kept}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        from lrmpc import interrupts

        print(
            f"lrmpc benchmark: interrupted; finished episodes are in {args.out / 'episodes.jsonl'}, "
            f"continue with --resume",
            file=sys.stderr,
        )
        return interrupts.exit_code(exc)

    _summarise(args, plan, result)
    return 0


def _summarise(args, plan, result) -> None:
    """After a run: what ran, the report, the SR table and the MCAP recordings asked for."""
    from lrmpc.eval.records import EPISODES_FILE, read_records
    from lrmpc.eval.report import write_report

    note = f" (kept {result.n_existing} from before)" if result.n_existing else ""
    dropped = "; dropped a truncated last line" if result.truncated_line_dropped else ""
    errors = f", {result.n_errors} error(s)" if result.n_errors else ""
    print(f"ran {result.n_run} episode(s) in {result.wall_s:.1f} s {_where(plan, result)}{errors}{note}{dropped}")
    if plan.faults.active or plan.decision_budget_ms is not None:
        budget = f", decision budget {plan.decision_budget_ms:g} ms" if plan.decision_budget_ms is not None else ""
        print(f"observation faults: {plan.faults.label()}{budget}")

    written = write_report(Path(args.out), paper=args.paper)
    report = next((p for p in written if Path(p).name == "report.md"), Path(args.out) / "report.md")
    print(f"report: {report} ({len(written)} file(s) in {args.out})")
    records, _ = read_records(Path(args.out) / EPISODES_FILE)
    print(sr_table(records, plan.methods, plan.scenario_names))
    if args.mcap_episodes:
        from lrmpc.eval.recording import RECORDINGS_DIR, record_benchmark_episodes

        paths, mismatches = record_benchmark_episodes(plan, args.out, args.mcap_episodes, records)
        print(f"recorded {len(paths)} episode(s) in {Path(args.out) / RECORDINGS_DIR}")
        for line in mismatches:
            print(f"lrmpc benchmark: warning: {line}", file=sys.stderr)


def _resume_note(plan, out: Path, existing: list[dict], truncated: bool) -> str:
    """What ``--resume`` is about to do: episodes kept and to run, and any line it drops."""
    from lrmpc.eval.records import EPISODES_FILE, read_records

    repairs: list[str] = []
    read_records(out / EPISODES_FILE, repairs)
    total = len(plan.keys())
    note = f"resuming {out}: {len(existing)} of {total} episode(s) done, {total - len(existing)} to run"
    if truncated and not repairs:
        note += f"; {out / EPISODES_FILE}: rewriting its last line, which lacks its newline"
    return "; ".join([note, *repairs])


def _where(plan, result) -> str:
    if plan.backend != "ray":
        return f"with {plan.workers} worker(s)"
    info = result.backend or {}
    cpus = info.get("cluster_cpus")
    where = "a local Ray instance" if info.get("started_local_instance") else "the Ray cluster"
    at = f" at {info['connected_to']}" if info.get("connected_to") else ""
    cap = f", at most {plan.workers} at once" if plan.workers else ""
    return f"on {where}{at}" + (f" ({cpus:g} CPUs{cap})" if cpus else "")


def sr_table(records: list[dict], methods, scenarios) -> str:
    """Success rate (%) per method (rows) and scenario (columns); ``n`` episodes and errors noted."""
    from lrmpc.eval.aggregate import summarize
    from lrmpc.eval.report import method_scenario_grid

    rows = [r for r in summarize(records) if r["n_episodes"] > 0]

    def cell(method, scenario, row):
        if row is None:
            return "-"
        text = f"{100.0 * row['n_success'] / row['n_episodes']:.0f}"
        return text + (f" ({row['n_errors']} err)" if row["n_errors"] else "")

    header = ["SR %"] + list(scenarios)
    body = method_scenario_grid(rows, methods, scenarios, cell)
    widths = [max(len(row[i]) for row in [header] + body) for i in range(len(header))]
    lines = [
        "  ".join(v.ljust(w) if i == 0 else v.rjust(w) for i, (v, w) in enumerate(zip(row, widths)))
        for row in [header] + body
    ]
    n_per = {r["n_episodes"] for r in rows}
    if len(n_per) == 1:
        lines.append(f"({n_per.pop()} episodes per cell)")
    return "\n".join(lines)


class _Progress:
    """A rich progress display: one task per (method, scenario) and the total, with ETA (on stderr)."""

    def __init__(self, plan):
        self.plan = plan
        self.console, self.progress = stderr_progress("{task.description:<32}", clock="both", status=False)
        self.tasks: dict[tuple[str, str], int] = {}
        self.total = None

    def __enter__(self):
        self.progress.__enter__()
        return self

    def __exit__(self, *exc):
        return self.progress.__exit__(*exc)

    def start(self, todo, existing) -> None:
        done: dict[tuple[str, str], int] = {}
        for r in existing:
            done[(r["method"], r["scenario"])] = done.get((r["method"], r["scenario"]), 0) + 1
        n = self.plan.episodes
        self.total = self.progress.add_task(
            "total", total=n * len(self.plan.methods) * len(self.plan.scenarios), completed=len(existing)
        )
        for s in self.plan.scenario_names:
            for m in self.plan.methods:
                self.tasks[(m, s)] = self.progress.add_task(f"{m} / {s}", total=n, completed=done.get((m, s), 0))
        if not self.console.is_terminal:
            print(
                f"benchmark: {len(todo)} episode(s) to run, {len(existing)} already done "
                f"({len(self.plan.methods)} method(s) x {len(self.plan.scenarios)} scenario(s) x {n})",
                file=sys.stderr,
            )
        self._logged = 0
        self._n_todo = len(todo)

    def advance(self, record) -> None:
        self.progress.advance(self.tasks[(record["method"], record["scenario"])])
        self.progress.advance(self.total)
        if record.get("outcome") == "error":
            self.progress.console.print(
                f"[red]error[/red] {record['method']} / {record['scenario']} / "
                f"episode {record['episode']}: {record.get('error')}",
                markup=True,
                highlight=False,
            )
        if not self.console.is_terminal:  # a log line every 10% instead of a live bar
            self._logged += 1
            step = max(1, -(-self._n_todo // 10))
            if self._logged % step == 0 or self._logged == self._n_todo:
                task = self.progress.tasks[self.total]
                eta = task.time_remaining
                eta_text = f", eta {eta:.0f} s" if eta is not None else ""
                print(f"benchmark: {task.completed:.0f}/{task.total:.0f} episodes{eta_text}", file=sys.stderr)
