"""``lrmpc benchmark``: run methods x scenarios x episodes in parallel, resumably, then write the report.

Everything is validated before anything is written. Records go to ``OUT/episodes.jsonl`` as each
episode finishes; ``OUT/config.json`` holds the resolved configuration; ``--resume`` continues a
killed run. ``--backend ray`` runs each episode as a Ray task on a cluster (``--address``, see
``docs/ray.md``) and writes exactly the same files. See :mod:`lrmpc.eval.runner` and
:mod:`lrmpc.eval.backends`.

Reliability options (:mod:`lrmpc.sim.faults`, :mod:`lrmpc.planning.guard`): ``--obs-noise SIGMA``
(``0.05`` or ``5%``: a fraction of each human's range and speed; ``0.1m``: absolute metres and m/s),
``--dropout P`` (missed detections), ``--latency-steps K`` (stale observations), ``--glitch P``
(NaN sensor glitches) and ``--decision-budget-ms B`` (flag slower decisions). They go into
``config.json`` and every record, and ``--resume`` checks them.
"""

from __future__ import annotations

import sys
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser(
        "benchmark",
        help="run methods on scenarios (parallel, resumable) and write a report",
        description="Run every (method, scenario, episode) once, in parallel worker processes; "
        "each finished episode is saved at once, so a killed run can be --resume'd.",
    )
    p.add_argument("--methods", default="orca,sf", help="comma-separated method names (default: orca,sf)")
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
    p.add_argument(
        "--checkpoint",
        type=Path,
        default=None,
        help="PENN checkpoint for lr-mpc (default: the shipped one); recorded in config.json",
    )
    add_set_argument(p)
    p.set_defaults(run=run)


def add_set_argument(parser) -> None:
    """``--set METHOD.OPTION=VALUE`` (repeatable); read back with :func:`parse_set_options`."""
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="METHOD.OPTION=VALUE",
        help="override one config option of a method (repeatable), e.g. --set lr-mpc.filters=none, "
        "--set hr-mpc.mpc.horizon=12, --set orca.time_horizon=3; VALUE is JSON (numbers, true/false, "
        "null, lists) or else a plain string; recorded in config.json and checked by --resume",
    )


def parse_set_options(items, methods) -> dict:
    """``{method: overrides}`` from ``--set`` items. A nested option (``hr-mpc.mpc.horizon``) starts
    from the method's own default of that sub-config, so its other fields keep their defaults.
    Unknown methods or options are one clear error."""
    import json

    from lrmpc.cli.main import CliError
    from lrmpc.planning.registry import method_config

    out: dict = {}
    for item in items:
        key, eq, raw = item.partition("=")
        method, dot, path = key.strip().partition(".")
        if not eq or not dot or not path:
            raise CliError(f"--set {item!r}: expected METHOD.OPTION=VALUE, e.g. lr-mpc.filters=none")
        if method not in methods:
            raise CliError(f"--set {item!r}: method {method!r} is not in --methods ({', '.join(methods)})")
        try:
            value = json.loads(raw)
        except ValueError:
            value = raw
        defaults = method_config(method)
        names = path.split(".")
        target, node = out.setdefault(method, {}), defaults
        for depth, name in enumerate(names):
            if not isinstance(node, dict) or name not in node:
                where = ".".join([method, *names[:depth]])
                allowed = ", ".join(sorted(node)) if isinstance(node, dict) else "none (not a sub-config)"
                raise CliError(f"--set {item!r}: {where} has no option {name!r}; options: {allowed}")
            if depth == len(names) - 1:
                target[name] = _typed(item, node[name], value, raw)
            else:
                target = target.setdefault(name, dict(node[name]) if isinstance(node[name], dict) else {})
                node = node[name]
    return out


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


def add_backend_arguments(parser, *, default_workers: int = 2) -> None:
    """``--workers``, ``--backend``, ``--address``, ``--max-retries``: shared by every command that runs
    episodes in parallel (``benchmark``; ``collect`` and ``reproduce`` should use it too), read back
    with :func:`backend_options`."""
    from lrmpc.eval.backends import DEFAULT_MAX_RETRIES  # stdlib only: cheap

    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help=f"episodes at once: local worker processes, 1 runs in-process (default {default_workers}); "
        "ray: at most this many tasks in flight and the CPUs of a locally started instance "
        "(default: all of the cluster's CPUs)",
    )
    parser.add_argument(
        "--backend",
        choices=["local", "ray"],
        default="local",
        help="where episodes run: local processes (default) or a Ray cluster (needs pip install lrmpc[ray])",
    )
    parser.add_argument(
        "--address",
        default="auto",
        help="Ray only: 'auto' (default: the cluster in RAY_ADDRESS or the last one 'ray start' started "
        "on this machine if it answers, else a new local instance), 'local' (always a new local "
        "instance), HOST:PORT of a head node, or ray://HOST:10001",
    )
    parser.add_argument(
        "--max-retries",
        type=int,
        default=None,
        help="re-runs of an episode whose worker process died before it is recorded as an error "
        f"(default {DEFAULT_MAX_RETRIES})",
    )
    parser.set_defaults(default_workers=default_workers)


def backend_options(args) -> dict:
    """Keyword arguments for :func:`lrmpc.eval.runner.plan_benchmark` (and
    :func:`lrmpc.eval.backends.make_executor`) from :func:`add_backend_arguments`' options."""
    from lrmpc.eval.backends import DEFAULT_MAX_RETRIES

    workers = args.workers
    if workers is None and args.backend == "local":
        workers = args.default_workers
    return {
        "workers": workers,
        "backend": args.backend,
        "address": args.address,
        "max_retries": DEFAULT_MAX_RETRIES if args.max_retries is None else args.max_retries,
    }


def _typed(item: str, default, value, raw: str):
    """``value`` checked against the type of the option's ``default`` (one clear error)."""
    from lrmpc.cli.main import CliError

    def bad(kind):
        return CliError(f"--set {item!r}: expected {kind} (the default is {default!r}), got {raw!r}")

    if default is None:
        return value
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise bad("true or false")
    elif isinstance(default, (int, float)):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad("a number")
        if isinstance(default, int) and not float(value).is_integer():
            raise bad("an integer")
        return type(default)(value)
    elif isinstance(default, str):
        return raw
    elif isinstance(default, (list, tuple)):
        if not isinstance(value, list):
            raise bad("a JSON list such as [1, 2]")
    elif isinstance(default, dict):
        raise CliError(f"--set {item!r}: a sub-config; set one of its options: {', '.join(sorted(default))}")
    return value


def method_overrides(args) -> dict:
    """Per-method config overrides from the options: ``--set`` items, and ``--checkpoint`` for ``lr-mpc``."""
    from lrmpc.cli.main import CliError

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    out = parse_set_options(getattr(args, "set", None) or [], methods)
    if getattr(args, "checkpoint", None) is None:
        return out
    if "lr-mpc" not in methods:
        raise CliError("--checkpoint is an lr-mpc option, but lr-mpc is not in --methods")
    out.setdefault("lr-mpc", {})["checkpoint"] = str(args.checkpoint)
    return out


def run(args) -> int:
    from lrmpc.eval.runner import BenchmarkAborted, plan_benchmark, prepare_run, read_records, run_benchmark

    plan = plan_benchmark(
        args.methods,
        args.scenarios,
        seed=args.seed,
        episodes=args.episodes,
        method_overrides=method_overrides(args),
        **backend_options(args),
        **fault_options(args),
    )
    prepare_run(plan, args.out, resume=args.resume)  # every check before the first write

    progress = _Progress(plan)
    try:
        with progress:
            result = run_benchmark(
                plan, args.out, resume=args.resume, on_start=progress.start, on_record=progress.advance
            )
    except BenchmarkAborted as exc:
        print(f"lrmpc benchmark: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        from lrmpc import interrupts

        print(
            f"lrmpc benchmark: interrupted; finished episodes are in {args.out / 'episodes.jsonl'}, "
            f"continue with --resume",
            file=sys.stderr,
        )
        return interrupts.exit_code(exc)

    note = f" (kept {result.n_existing} from before)" if result.n_existing else ""
    dropped = "; dropped a truncated last line" if result.truncated_line_dropped else ""
    errors = f", {result.n_errors} error(s)" if result.n_errors else ""
    print(f"ran {result.n_run} episode(s) in {result.wall_s:.1f} s {_where(plan, result)}{errors}{note}{dropped}")
    if plan.faults.active or plan.decision_budget_ms is not None:
        budget = f", decision budget {plan.decision_budget_ms:g} ms" if plan.decision_budget_ms is not None else ""
        print(f"observation faults: {plan.faults.label()}{budget}")

    from lrmpc.eval.report import write_report

    written = write_report(Path(args.out), paper=args.paper)
    report = next((p for p in written if Path(p).name == "report.md"), Path(args.out) / "report.md")
    print(f"report: {report} ({len(written)} file(s) in {args.out})")
    records, _ = read_records(Path(args.out) / "episodes.jsonl")
    print(sr_table(records, plan.methods, plan.scenario_names))
    return 0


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
    counts: dict[tuple[str, str], list[int]] = {}
    for r in records:
        c = counts.setdefault((r["method"], r["scenario"]), [0, 0, 0])  # n, successes, errors
        c[0] += 1
        c[1] += r.get("outcome") == "success"
        c[2] += r.get("outcome") == "error"

    def cell(m, s):
        n, succ, err = counts.get((m, s), (0, 0, 0))
        if n == 0:
            return "-"
        text = f"{100.0 * succ / n:.0f}"
        return text + (f" ({err} err)" if err else "")

    header = ["SR %"] + list(scenarios)
    rows = [[m] + [cell(m, s) for s in scenarios] for m in methods]
    widths = [max(len(row[i]) for row in [header] + rows) for i in range(len(header))]
    lines = [
        "  ".join(v.ljust(w) if i == 0 else v.rjust(w) for i, (v, w) in enumerate(zip(row, widths)))
        for row in [header] + rows
    ]
    n_per = {n for n, _, _ in counts.values()}
    if len(n_per) == 1:
        lines.append(f"({n_per.pop()} episodes per cell)")
    return "\n".join(lines)


class _Progress:
    """A rich progress display: one task per (method, scenario) and the total, with ETA (on stderr)."""

    def __init__(self, plan):
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.plan = plan
        self.console = Console(stderr=True)
        self.progress = Progress(
            TextColumn("{task.description:<32}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TextColumn("eta"),
            TimeRemainingColumn(),
            console=self.console,
            transient=False,
            disable=not self.console.is_terminal,
        )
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
