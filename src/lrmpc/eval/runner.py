"""Parallel, resumable benchmark runs: every (method, scenario, episode) once, one JSON line each.

A run directory holds

- ``config.json``: the fully resolved configuration (method configs, full scenario definitions,
  seed, number of episodes, versions, git commit, start time), written atomically;
- ``episodes.jsonl``: one record per finished episode (:func:`lrmpc.eval.metrics.episode_record`,
  or an ``outcome: "error"`` record when the episode raised), appended by the parent process only,
  flushed and fsynced as soon as the episode finishes, in completion order (read and appended
  through :mod:`lrmpc.eval.records`, the one reader of the file).

A run killed at any moment therefore keeps every finished episode (at worst the last line is
truncated); :func:`run_benchmark` with ``resume=True`` drops such a line, checks that the stored
configuration is the same, and runs only the missing keys. A run holds an exclusive lock on
``DIR/.lock`` (``flock``, released by the OS when the process dies), so two runs never write into
the same directory at once.

Episode ``i`` of a scenario is ``run_episode(make_planner(method), scenario, seed=seed, episode=i,
faults=plan.faults, decision_budget_ms=plan.decision_budget_ms)``; workers build the planner themselves
from the method name, so planners are never pickled and ``workers=1`` (in-process, no pool) gives the
same records as any number of worker processes.

Reliability settings (``--obs-noise``, ``--dropout``, ``--latency-steps``, ``--decision-budget-ms``):
the observation faults (:class:`lrmpc.sim.faults.ObservationFaults`, seeded from ``(seed, episode)``,
so identical in every worker and backend) and the per-decision budget of the planner guard
(:mod:`lrmpc.planning.guard`; every episode runs guarded) are part of the run's identity: they are
written to ``config.json`` (``faults``, ``decision_budget_ms``), checked on ``--resume`` (a run stored
without them had none), and copied into every record (:data:`RELIABILITY_FIELDS`). A planner
exception makes no error record: it is a guarded fallback, counted in ``n_planner_errors``
with the first message in ``planner_error``. ``n_over_budget`` depends on wall time, like
:data:`lrmpc.eval.metrics.TIMING_FIELDS` (it is always 0 without a budget).

Where episodes run is the plan's ``backend`` (:mod:`lrmpc.eval.executors`): ``local`` worker processes
use the ``spawn`` start method (no state, threads, locks or open files, is inherited from the parent,
and each worker exits if the parent dies, so killed runs leave no orphans behind); ``ray`` runs each
episode as one Ray task on a cluster (``address``). Either way the records come back to this process,
which alone writes them, in completion order: the files, resume and progress are the same, and so
are the records (ignoring :data:`lrmpc.eval.metrics.TIMING_FIELDS`). An episode whose worker process
died (either backend) is re-run up to ``max_retries`` times and then written as an error record
(``"worker_lost": true``), and the run goes on;
``--resume`` keeps error records, like every other record.
"""

from __future__ import annotations

import contextlib
import json
import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from lrmpc.checks import ConfigError
from lrmpc.eval.episode_task import RELIABILITY_FIELDS, error_record, reliability_fields, run_one  # noqa: F401
from lrmpc.eval.executors import (
    BACKENDS,
    DEFAULT_MAX_RETRIES,
    PoolBroken,
    check_backend,
    is_worker_death,
    make_executor,
)
from lrmpc.eval.records import (
    CONFIG_FILE,
    EPISODES_FILE,
    EpisodeWriter,
    Key,
    dump_json,
    read_records,
    record_key,
    record_line,
)
from lrmpc.eval.run_config import check_resume_config, resolved_config  # noqa: F401  (re-exported)
from lrmpc.io import write_atomic
from lrmpc.sim.faults import NO_FAULTS, ObservationFaults

LOCK_FILE = ".lock"


class BenchmarkError(ValueError):
    """A benchmark that cannot be started or resumed as asked; the message says why and what to do."""


class BenchmarkOptionError(BenchmarkError, ConfigError):
    """A benchmark option out of its range (a :class:`~lrmpc.checks.ConfigError`: the CLI names its flag)."""


class BenchmarkAborted(RuntimeError):
    """A run that stopped early (a worker process died); finished episodes are saved."""


@dataclass(frozen=True)
class BenchmarkPlan:
    """A validated benchmark: methods (registry names), scenarios (``ScenarioConfig``), seed, episodes, and
    where it runs: ``backend`` (``local``/``ray``), ``workers`` (episodes at once; None only for ``ray``:
    all of the cluster's CPUs), ``address`` (Ray only) and ``max_retries`` (see :mod:`lrmpc.eval.executors`)."""

    methods: tuple[str, ...]
    scenarios: tuple  # tuple[ScenarioConfig, ...]
    seed: int = 0
    episodes: int = 100
    workers: int | None = 1
    method_configs: dict = field(default_factory=dict)
    backend: str = "local"
    address: str = "auto"
    max_retries: int = DEFAULT_MAX_RETRIES
    faults: ObservationFaults = NO_FAULTS
    decision_budget_ms: float | None = None
    method_overrides: dict = field(default_factory=dict)

    @property
    def scenario_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.scenarios)

    def keys(self) -> list[Key]:
        """Every key of the run, interleaved (episode-major, then scenario, then method) so that a
        partial run covers all methods and scenarios about equally."""
        return [(m, s, i) for i in range(self.episodes) for s in self.scenario_names for m in self.methods]

    def identity(self) -> dict:
        """The part of the configuration that determines the records (compared on resume); files
        (checkpoints, recordings) by their portable name and content hash
        (:func:`lrmpc.eval.records.portable_paths`), never by this machine's absolute path."""
        from lrmpc.eval.records import portable_paths

        return {
            "methods": portable_paths({m: self.method_configs[m] for m in self.methods}),
            "scenarios": portable_paths({s.name: s.to_dict() for s in self.scenarios}),
            "seed": self.seed,
            "faults": self.faults.to_dict(),
            "decision_budget_ms": self.decision_budget_ms,
        }


def _split(text: str | Sequence[str], option: str = "methods") -> list[str]:
    """The names of a comma-separated option (or a list); an empty name between commas is an error."""
    if not isinstance(text, str):
        return [item.strip() for item in text if item.strip()]
    names = [item.strip() for item in text.split(",")]
    if len(names) > 1 and not all(names):
        raise BenchmarkError(f"the {option} {text!r}: one has an empty name (two commas in a row or a comma at an end)")
    return [n for n in names if n]


def plan_benchmark(
    methods: str | Sequence[str],
    scenarios: str | Sequence,
    *,
    seed: int = 0,
    episodes: int = 100,
    workers: int | None = 1,
    backend: str = "local",
    address: str = "auto",
    max_retries: int = DEFAULT_MAX_RETRIES,
    faults: ObservationFaults | dict | None = None,
    decision_budget_ms: float | None = None,
    method_overrides: dict | None = None,
) -> BenchmarkPlan:
    """Validate everything (before anything is written) and resolve method configs and scenarios.

    ``methods``: registry names (comma-separated string or list). ``scenarios``: ``"all"`` (the four
    paper scenarios), names, ``.yaml``/``.json`` paths or ``ScenarioConfig`` objects.
    ``faults``: observation faults (an ``ObservationFaults`` or its dict; None: none);
    ``decision_budget_ms``: the guard's per-decision budget (None: none).
    ``method_overrides``: ``{method: {option: value}}`` config overrides (e.g. an ``lr-mpc``
    ``checkpoint``); they are part of the resolved configs in ``config.json`` and reach the workers.
    Raises :class:`BenchmarkError` (or the registry's / scenario loader's / fault config's ``ValueError``), and
    :class:`lrmpc.eval.executors.RayNotInstalled` (an ``ImportError``) for ``backend="ray"`` without Ray.
    """
    workers, faults, decision_budget_ms = _run_options(
        backend, episodes, workers, max_retries, address, seed, faults, decision_budget_ms
    )
    names, overrides, configs = _methods(methods, method_overrides)
    loaded = _scenarios(scenarios)
    _check_worlds(names, configs, loaded)
    check_backend(backend)  # Ray installed? (after the cheap checks, before anything is written)
    return BenchmarkPlan(
        methods=tuple(names),
        scenarios=tuple(loaded),
        seed=seed,
        episodes=episodes,
        workers=workers,
        method_configs=configs,
        backend=backend,
        address=address.strip(),
        max_retries=max_retries,
        faults=faults,
        decision_budget_ms=decision_budget_ms,
        method_overrides={m: dict(o) for m, o in overrides.items() if o},
    )


def _option(field: str, ok: bool, requirement: str, value) -> None:
    if not ok:
        raise BenchmarkOptionError("benchmark", field, requirement, value)


def _whole(v, low: int) -> bool:
    return not isinstance(v, bool) and isinstance(v, int) and v >= low


def _run_options(backend, episodes, workers, max_retries, address, seed, faults, decision_budget_ms):
    """The run's options checked: ``(workers, faults, decision_budget_ms)`` resolved."""
    _option("backend", backend in BACKENDS, "one of " + ", ".join(BACKENDS), backend)
    _option("episodes", _whole(episodes, 1), "an integer >= 1", episodes)
    if workers is None and backend == "local":
        workers = 1
    _option("workers", workers is None or _whole(workers, 1), "an integer >= 1", workers)
    _option("max_retries", _whole(max_retries, 0), "an integer >= 0", max_retries)
    ok = isinstance(address, str) and bool(address.strip())
    _option("address", ok, "'auto', 'local', HOST:PORT or ray://HOST:PORT", address)
    _option("seed", _whole(seed, 0), "an integer >= 0", seed)
    if not isinstance(faults, ObservationFaults):
        faults = ObservationFaults.from_dict(faults)  # raises FaultConfigError (a ValueError) naming the option
    if decision_budget_ms is not None:
        v = decision_budget_ms
        ok = not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v) and v > 0
        _option("decision_budget_ms", ok, "a positive number", v)
        decision_budget_ms = float(decision_budget_ms)
    return workers, faults, decision_budget_ms


def _methods(methods, method_overrides) -> tuple[list[str], dict, dict]:
    """``(names, overrides, resolved configs)`` of the methods (no duplicates, overrides only of them)."""
    from lrmpc.planning.registry import method_config

    names = _split(methods)
    if not names:
        raise BenchmarkError("the list of methods is empty")
    dup = sorted({m for m in names if names.count(m) > 1})
    if dup:
        raise BenchmarkError(f"method {dup[0]!r} is listed twice")
    overrides = dict(method_overrides or {})
    extra = sorted(set(overrides) - set(names))
    if extra:
        raise BenchmarkError(f"method options given for {extra[0]!r}, which is not among the methods")
    configs = {m: method_config(m, **overrides.get(m, {})) for m in names}  # raises UnknownMethodError
    return names, overrides, configs


def _check_worlds(names: list[str], configs: dict, scenarios: list) -> None:
    """Refuse a method that says it cannot work in one of the scenarios (one line naming both)."""
    from lrmpc.planning.registry import unsupported_world

    for m in names:
        for s in scenarios:
            why = unsupported_world(m, s, configs[m])
            if why is not None:
                raise BenchmarkError(f"method {m} cannot run in scenario {s.name}: {why}")


def _scenarios(scenarios) -> list:
    """The scenarios loaded (``"all"``: the paper's four), with unique names."""
    from lrmpc.sim.scenario import SCENARIO_NAMES, ScenarioConfig, load_scenario

    if isinstance(scenarios, str):
        specs = list(SCENARIO_NAMES) if scenarios.strip() == "all" else _split(scenarios, "scenarios")
    else:
        specs = list(scenarios)
    if not specs:
        raise BenchmarkError("the list of scenarios is empty")
    loaded = []
    for spec in specs:
        if spec == "all":
            loaded.extend(load_scenario(n) for n in SCENARIO_NAMES)
        else:
            loaded.append(spec if isinstance(spec, ScenarioConfig) else load_scenario(spec))
    names = [s.name for s in loaded]
    dup = sorted({s for s in names if names.count(s) > 1})
    if dup:
        raise BenchmarkError(f"scenario name {dup[0]!r} appears twice (scenario names must be unique)")
    return loaded


# --------------------------------------------------------------------------------------------------
# The run


@dataclass
class BenchmarkResult:
    """What one call of :func:`run_benchmark` did."""

    out: Path
    plan: BenchmarkPlan
    n_total: int
    n_existing: int
    n_run: int = 0
    n_errors: int = 0
    wall_s: float = 0.0
    truncated_line_dropped: bool = False
    backend: dict = field(default_factory=dict)


def prepare_run(plan: BenchmarkPlan, out: Path, *, resume: bool = False) -> tuple[list[dict], bool, dict]:
    """Check ``out`` against ``plan`` without writing anything: (existing records, truncated?, config to write).

    Raises :class:`BenchmarkError` for an existing run without ``resume``, a missing or different
    stored configuration with ``resume``, or stored records that do not belong to ``plan``.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise BenchmarkError(f"--out {out} exists and is not a directory")
    episodes_path, config_path = out / EPISODES_FILE, out / CONFIG_FILE
    has_records = episodes_path.exists() and episodes_path.stat().st_size > 0
    config = resolved_config(plan)
    if not resume:
        if has_records:
            raise BenchmarkError(
                f"{episodes_path} already holds episodes; use --resume to continue that run or another --out"
            )
        return [], False, config
    if not has_records:
        if config_path.exists():
            stored = _read_config(config_path)
            problems = check_resume_config(stored, plan)
            if problems:
                raise BenchmarkError(f"--resume: the configuration differs from {config_path}: {'; '.join(problems)}")
        return [], False, config
    if not config_path.exists():
        raise BenchmarkError(
            f"--resume: {episodes_path} exists but {config_path} is missing; "
            f"cannot check that the configuration is the same"
        )
    stored = _read_config(config_path)
    problems = check_resume_config(stored, plan)
    if problems:
        raise BenchmarkError(f"--resume: the configuration differs from {config_path}: {'; '.join(problems)}")
    records, truncated = read_records(episodes_path)
    valid = set(plan.keys())
    foreign = [record_key(r) for r in records if record_key(r) not in valid]
    if foreign:
        raise BenchmarkError(
            f"--resume: {episodes_path} holds {len(foreign)} record(s) outside this run, e.g. {foreign[0]}"
        )
    # keep what was stored about the original run; note this resumption
    config["start_time"], resumed = stored.get("start_time", config["start_time"]), config["start_time"]
    config["resumed_at"] = [*stored.get("resumed_at", []), resumed]
    return records, truncated, config


def _read_config(path: Path) -> dict:
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise BenchmarkError(f"cannot read {path}: {exc}") from exc
    if not isinstance(data, dict):
        raise BenchmarkError(f"{path} does not hold a configuration mapping")
    return data


def run_benchmark(
    plan: BenchmarkPlan,
    out: Path,
    *,
    resume: bool = False,
    on_start: Callable[[list[Key], list[dict]], None] | None = None,
    on_record: Callable[[dict], None] | None = None,
) -> BenchmarkResult:
    """Run every missing key of ``plan`` into ``out`` (see the module docstring).

    ``on_start(todo_keys, existing_records)`` is called once before the first episode, and
    ``on_record(record)`` after each finished episode has been written (progress display).
    """
    out = Path(out)
    prepare_run(plan, out, resume=resume)  # every check before the first write
    out.mkdir(parents=True, exist_ok=True)
    with _RunLock(out):
        # checked again under the lock: another run may have written in between
        existing, truncated, config = prepare_run(plan, out, resume=resume)
        return _run_locked(plan, out, resume, existing, truncated, config, on_start, on_record)


def _run_locked(plan, out, resume, existing, truncated, config, on_start, on_record) -> BenchmarkResult:
    done = {record_key(r) for r in existing}
    todo = [k for k in plan.keys() if k not in done]
    episodes_path = out / EPISODES_FILE
    if truncated or (resume and existing):
        # rewrite without the truncated last line (and without duplicates), atomically
        write_atomic(episodes_path, "".join(record_line(r) for r in existing))
    elif episodes_path.exists() and not resume:
        episodes_path.unlink()  # empty file of an earlier attempt
    result = BenchmarkResult(
        out=out, plan=plan, n_total=len(plan.keys()), n_existing=len(existing), truncated_line_dropped=truncated
    )
    executor = make_executor(
        plan.backend if todo else "local", workers=plan.workers, address=plan.address, max_retries=plan.max_retries
    )
    with executor:  # Ray: connects (or starts a local instance) here, so config.json can say where it ran
        if todo:
            config["backend"] = executor.describe()
        write_atomic(out / CONFIG_FILE, dump_json(config, indent=2) + "\n")
        result.backend = config["backend"]
        if on_start is not None:
            on_start(todo, existing)
        t0 = time.perf_counter()
        scenarios = {s.name: s for s in plan.scenarios}
        records = _execute(
            executor, todo, scenarios, plan.seed, plan.faults, plan.decision_budget_ms, plan.method_overrides
        )
        # closing: an interrupt stops the workers at once (lrmpc.eval.executors), it does not wait for them
        with EpisodeWriter(episodes_path) as writer, contextlib.closing(records):
            for record in records:
                writer.append(record)
                result.n_run += 1
                result.n_errors += record.get("outcome") == "error"
                if on_record is not None:
                    on_record(record)
        result.wall_s = time.perf_counter() - t0
    return result


class _RunLock:
    """An exclusive ``flock`` on ``DIR/.lock`` for the whole run (released by the OS if the process dies),
    so that two runs never write into the same directory."""

    def __init__(self, out: Path):
        self.path = Path(out) / LOCK_FILE
        self._f = None

    def __enter__(self):
        try:
            import fcntl
        except ImportError:  # not POSIX: no locking
            return self
        self._f = open(self.path, "a")  # noqa: SIM115 (closed in __exit__)
        try:
            fcntl.flock(self._f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            self._f.close()
            self._f = None
            raise BenchmarkError(
                f"another lrmpc benchmark is running in {self.path.parent} (locked {self.path})"
            ) from exc
        return self

    def __exit__(self, *exc):
        if self._f is not None:
            self._f.close()  # releases the lock


def episode_tasks(
    todo: Sequence[Key],
    scenarios: dict,
    seed: int,
    faults: ObservationFaults = NO_FAULTS,
    budget_ms=None,
    overrides: dict | None = None,
) -> list[tuple]:
    """The :func:`run_one` argument tuples of ``todo`` (``scenarios``: name -> ``ScenarioConfig``;
    ``overrides``: ``{method: config overrides}``, a seventh element only for methods that have some or
    that a worker must be given, :func:`~lrmpc.planning.registry.shipped_spec`, the eighth)."""
    from lrmpc.planning.registry import shipped_spec

    f = faults.to_dict()
    overrides = overrides or {}
    shipped = {m: shipped_spec(m) for m in {k[0] for k in todo}}
    tasks = []
    for method, scenario, episode in todo:
        task = (method, scenarios[scenario], seed, episode, f, budget_ms)
        if shipped[method] is not None:
            task += (overrides.get(method) or None, shipped[method])
        elif overrides.get(method):
            task += (overrides[method],)
        tasks.append(task)
    return tasks


def lost_record(task: tuple, exc: BaseException) -> dict:
    """The error record of a :func:`run_one` task that gave no record: its worker died more often than
    allowed (``worker_lost: true``), or its record could not be sent back."""
    method, scenario, seed, episode = task[:4]
    record = error_record(method, scenario.name, episode, seed, exc)
    record["worker_lost"] = is_worker_death(exc)
    return record


def _execute(
    executor, todo: list[Key], scenarios: dict, seed: int, faults=NO_FAULTS, budget_ms=None, overrides=None
) -> Iterable[dict]:
    """Records of ``todo`` in completion order, from ``executor`` (:mod:`lrmpc.eval.executors`)."""
    tasks = episode_tasks(todo, scenarios, seed, faults, budget_ms, overrides)
    results = executor.imap_unordered(run_one, tasks, on_lost=lost_record)
    try:
        with contextlib.closing(results):
            for _, record in results:
                yield record
    except PoolBroken as exc:
        method, scenario, _, episode = exc.task[:4]
        raise BenchmarkAborted(
            f"a worker process died (while running {method}/{scenario.name}/{episode} "
            f"or another episode): {exc.__cause__ or exc}; finished episodes are saved, "
            f"continue with --resume"
        ) from exc
