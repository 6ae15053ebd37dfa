"""Helpers shared by the ``lrmpc`` sub-commands: the user-error type, output directories, the parallel
backend options and per-method config overrides (``--set``, artefact options such as ``--checkpoint``).
Sub-command modules import these from here, never from each other or from :mod:`lrmpc.cli.main`."""

from __future__ import annotations

from pathlib import Path


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


def config_error_message(exc, parser, aliases: dict | None = None) -> str:
    """A library's :class:`~lrmpc.checks.ConfigError` said in the command's terms: the field becomes the
    flag that sets it (``aliases`` ``{field: "--flag"}`` first, else the option of ``parser`` whose
    ``dest`` is the field), e.g. ``--candidates-per-step must be an integer >= 0, got -1``; a field no
    flag sets keeps the library's words (``orca.time_horizon must be > 0, got -1.0``)."""
    flag = (aliases or {}).get(exc.field)
    if flag is None and parser is not None:
        flag = next((a.option_strings[-1] for a in parser._actions if a.dest == exc.field and a.option_strings), None)
    return str(exc) if flag is None else f"{flag} must be {exc.requirement}, got {exc.value!r}"


def make_out_dir(out: Path) -> Path:
    """Create the output directory; a path that cannot be one is a user error (``ValueError``)."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"cannot create output directory {out}: {exc.strerror or exc}") from exc
    return out


def stderr_progress(label: str, *, clock: str = "elapsed", status: bool = True):
    """``(console, progress)``: a rich display on stderr with a ``label`` column (a rich format
    string, e.g. ``"{task.description:<38}"``), a bar, done / total, the time (``clock``:
    ``"elapsed"``, ``"remaining"`` or ``"both"``, elapsed then "eta" and the remaining time) and,
    with ``status``, each task's ``status`` field; drawn only when stderr is a terminal (commands
    print log lines otherwise)."""
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    times = {
        "elapsed": [TimeElapsedColumn()],
        "remaining": [TimeRemainingColumn()],
        "both": [TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn()],
    }[clock]
    console = Console(stderr=True)
    progress = Progress(
        TextColumn(label),
        BarColumn(),
        MofNCompleteColumn(),
        *times,
        *([TextColumn("{task.fields[status]}")] if status else []),
        console=console,
        transient=False,
        disable=not console.is_terminal,
    )
    return console, progress


def add_backend_arguments(parser, *, default_workers: int = 2) -> None:
    """``--workers``, ``--backend``, ``--address``, ``--max-retries``: shared by every command that runs
    episodes in parallel (``benchmark``, ``collect``, ``reproduce``), read back
    with :func:`backend_options`."""
    from lrmpc.eval.executors import DEFAULT_MAX_RETRIES  # stdlib only: cheap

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
    :func:`lrmpc.eval.executors.make_executor`) from :func:`add_backend_arguments`' options."""
    from lrmpc.eval.executors import DEFAULT_MAX_RETRIES

    workers = args.workers
    if workers is None and args.backend == "local":
        workers = args.default_workers
    return {
        "workers": workers,
        "backend": args.backend,
        "address": args.address,
        "max_retries": DEFAULT_MAX_RETRIES if args.max_retries is None else args.max_retries,
    }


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


def _typed(item: str, default, value, raw: str):
    """``value`` checked against the type of the option's ``default`` (one clear error)."""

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


def add_artefact_arguments(parser, *, several: bool = True) -> None:
    """One option per artefact flag in the registry (``--checkpoint``, ``--weights``: files a method
    loads instead of its default, :class:`lrmpc.planning.registry.Artefact`); read back with
    :func:`artefact_options`. ``several``: the command runs several methods (help says which)."""
    from lrmpc.planning.registry import PLANNERS, artefact_flags

    for flag in artefact_flags():
        owners = [(s.name, a) for s in PLANNERS.values() if (a := s.artefact(flag)) is not None]
        what = "; ".join(f"{a.description} for {name}" for name, a in owners)
        parser.add_argument(
            f"--{flag}",
            type=Path,
            default=None,
            help=f"{what} (default: the shipped one)" + ("; recorded in config.json" if several else ""),
        )


def artefact_options(args, methods) -> dict:
    """``{method: {option: path}}`` from :func:`add_artefact_arguments`' options given for ``methods``."""
    from lrmpc.planning.registry import artefact_flags, artefact_overrides

    out: dict = {}
    for flag in artefact_flags():
        path = getattr(args, flag, None)
        if path is None:
            continue
        try:
            for method, opts in artefact_overrides(methods, flag, path).items():
                out.setdefault(method, {}).update(opts)
        except ValueError as exc:
            raise CliError(str(exc)) from exc
    return out


def method_overrides(args) -> dict:
    """Per-method config overrides from the options: ``--set`` items and the artefact options
    (:func:`artefact_options`); an artefact option wins over a ``--set`` of the same config field."""
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    out = parse_set_options(getattr(args, "set", None) or [], methods)
    for method, opts in artefact_options(args, methods).items():
        out.setdefault(method, {}).update(opts)
    return out
