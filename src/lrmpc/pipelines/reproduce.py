"""``lrmpc reproduce``: the paper's evaluation end to end, as a chain of skippable, resumable stages.

Stages, each in its own directory of the output ``OUT``::

    collect/    risk.npz                 HR-MPC risk dataset on the training seed (lrmpc.pipelines.collect),
                                         HR-MPC in the paper's set-up (``paper_options``) driving
    train/      penn.pt, penn.curve.*    the PENN trained on it, thresholds from its validation split
    rl/         attn_rnn.pt              (only with train_rl) AttnRNN trained with PPO (lrmpc.learning.rl)
    flagship/   penn_outcome.pt, ...     (only with train_flagship) the flagship lr-mpc's PENN by its recipe
                                         (lrmpc.pipelines.flagship: outcome labels, training seed 1)
    benchmark/  episodes.jsonl, ...      the paper's methods (registry specs with a paper name, in the
                                         paper's set-up: ``PlannerSpec.paper_options``) and their
                                         variants (the flagship lr-mpc) on the four scenarios, evaluation
                                         seed 0, episodes 0..N-1
                                         (lrmpc.eval.runner); a method whose artefact an earlier stage
                                         trains (``Artefact.produced_by``: lr-mpc-paper's checkpoint, with
                                         train_rl attn-rnn's weights) uses *this run's* file
    report/     fig9_*.png, *.gif        Fig. 9 and the LR-MPC animation; the benchmark's report.md,
                                         summary.csv and zone figures (lrmpc.eval.report.write_report)
    report.md                            the reproduction report (tables vs paper, figures, timings)
    reproduce.json                       configuration, command, commit and every invocation's timings

Each stage body calls the function its CLI command calls (``collect``:
:func:`lrmpc.pipelines.collect.collect`; ``train``: :func:`lrmpc.pipelines.train_risk.train_risk`;
``rl``: :func:`lrmpc.learning.rl.train`; ``benchmark``: :func:`lrmpc.eval.runner.run_benchmark`;
``report``: :func:`lrmpc.eval.report.write_report`, the Fig. 9 episodes, and
:mod:`lrmpc.pipelines.reproduce_report` for ``report.md``).

Skipping rules
--------------
The stages run on :mod:`lrmpc.pipelines.engine`: each keeps a manifest with its config hash and
output digests; a stage is **skipped** when its manifest says ``done`` with the same config hash
and every listed output still has its recorded digest. Otherwise it runs; because
downstream configurations contain the upstream hashes and digests, a changed configuration redoes
that stage and every stage after it. An interrupted stage (manifest ``running`` with the same hash)
**continues**: collection reuses its finished episode shards, the benchmark resumes its
``episodes.jsonl`` (``run_benchmark(resume=True)``; asking for more episodes than a finished run has
also continues it), RL training resumes its checkpoint. A ``running`` manifest of another
configuration, or a damaged output, makes the stage start over (its old outputs are removed first).
``fresh=True`` removes every stage directory and redoes everything; ``redo=STAGE`` redoes that stage
and every later one. Code changes are not part of any hash (only the package version is): after
changing a planner, redo from the stage that uses it. Where episodes run (workers,
backend) is not part of any configuration: it does not change the records.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

from lrmpc.eval.executors import single_thread_blas
from lrmpc.io import provenance, write_atomic
from lrmpc.pipelines.engine import (
    MANIFEST,
    Progress,
    Stage,
    canonical_json,
    clear_stage,
    file_digest,
    now,
    run_stages,
)
from lrmpc.pipelines.reproduce_config import (  # noqa: F401  (re-exported: the reproduction's names)
    CHECKPOINT,
    DATASET,
    FIGURE_SCENARIO,
    FLAGSHIP_CHECKPOINT,
    REPORT_FILE,
    RL_WEIGHTS,
    STAGES,
    STATE_FILE,
    Context,
    ReproduceConfig,
    ReproduceError,
    figure_episode,
    figure_times,
    records,
)


def _scenarios(cfg: ReproduceConfig) -> list:
    from lrmpc.sim.scenario import load_scenario

    loaded = [load_scenario(s) for s in cfg.scenarios]
    if cfg.scenario_time_limit is not None:
        loaded = [s.replace(time_limit=float(cfg.scenario_time_limit)) for s in loaded]
    return loaded


def _collect_settings(c):
    """What each collected episode records; the driver is the paper's HR-MPC (its ``paper_options``),
    the features those of the shipped paper PENN (``penn.pt``, schema version 4)."""
    from lrmpc.pipelines.collect import CollectConfig

    return CollectConfig(
        candidates_per_step=c.candidates_per_step, max_steps=c.collect_max_steps, paper_setup=True, feature_version=4
    )


def _collect_config(ctx: Context) -> dict:
    from lrmpc import __version__

    c = ctx.config
    return {
        "collect_config": _collect_settings(c).to_dict(),
        "episodes": c.collect_episodes,
        "seed": c.collect_seed,
        "scenarios": list(c.scenarios),
        "max_samples": c.max_samples,
        "package_version": __version__,
    }


def _run_collect(ctx: Context, partial: bool) -> list[Path]:
    from lrmpc.pipelines.collect import collect

    c, p = ctx.config, ctx.progress
    cc = _collect_settings(c)
    state = {"samples": 0}

    def on_start(todo, reused):
        p.stage_start("collect", todo, f"{todo} episode(s), {reused} reused")

    def on_episode(res):
        state["samples"] += len(res.get("labels", ()))
        p.stage_advance("collect", 1, f"{state['samples']} samples")

    res = collect(
        ctx.path("collect", DATASET),
        scenarios=",".join(c.scenarios),
        episodes=c.collect_episodes,
        seed=c.collect_seed,
        config=cc,
        max_samples=c.max_samples,
        on_start=on_start,
        on_episode=on_episode,
        **ctx.backend,
    )
    if res.errors:
        raise ReproduceError(f"collect: {res.failure_summary()}; rerun with --resume to retry them")
    return [res.path]


def _train_config(ctx: Context) -> dict:
    from lrmpc.learning.thresholds import DEFAULT_CVAR_EPS

    c = ctx.config
    return {
        "upstream": ctx.upstream("collect"),
        "max_epochs": c.max_epochs,
        "seed": c.train_seed,
        "hidden": c.hidden,
        "torch_threads": 1,
        "cvar_eps": DEFAULT_CVAR_EPS,
    }


def _run_train(ctx: Context, partial: bool) -> list[Path]:
    """``lrmpc train-risk`` with its defaults (thresholds from the validation split)."""
    from lrmpc.learning.dataset import load_dataset
    from lrmpc.learning.train import TrainConfig
    from lrmpc.pipelines.train_risk import train_risk

    c, p = ctx.config, ctx.progress
    data_path = ctx.path("collect", DATASET)
    data = load_dataset(data_path)
    p.stage_start("train", c.max_epochs, f"{len(data)} samples")

    def on_epoch(info):
        vals = " ".join("-" if v is None else f"{v:+.3f}" for v in info["val"])
        p.stage_advance("train", 1, f"val NLL {vals}, training {sum(info['active'])}/{len(info['active'])}")

    trained = train_risk(
        data,
        ctx.path("train", CHECKPOINT),
        config=TrainConfig(max_epochs=c.max_epochs, seed=c.train_seed),
        hidden=c.hidden,
        threads=1,
        data_path=str(data_path),
        on_epoch=on_epoch,
    )
    s, th = trained.result.summary, trained.header["thresholds"]
    p.log(
        f"train: {s['epochs_run']} epoch(s) in {s['wall_s']:.1f} s; thresholds E_delta {th['jrd']:.4g}, "
        f"eps {th['cvar_eps']:g}, mu_bar {th['cvar']:.4g}"
    )
    return [trained.paths[k] for k in ("checkpoint", "curve_json", "curve_png")]


def _rl_config(ctx: Context) -> dict:
    from lrmpc.learning.rl import TrainConfig

    return {"steps": ctx.config.rl_steps, "train_config": TrainConfig().to_dict()}


def _run_rl(ctx: Context, partial: bool) -> list[Path]:
    from lrmpc.learning.rl import train

    c, p = ctx.config, ctx.progress
    run_dir = ctx.out / "rl" / "run"
    resume = partial and (run_dir / "checkpoint.pt").is_file()
    p.stage_start("rl", None, f"{c.rl_steps} PPO timesteps" + (" (resumed)" if resume else ""))
    weights = ctx.path("rl", RL_WEIGHTS)
    train(c.rl_steps, weights, run_dir=run_dir, resume=resume, log=lambda m: p.stage_advance("rl", 0, str(m)))
    return [weights]


def _artefacts(ctx: Context) -> dict[str, dict[str, tuple[Path, bool]]]:
    """``{method: {option: (path, trained_here)}}``: every artefact of the benchmarked methods, the file
    an active stage of this run trains (``Artefact.produced_by``) or else the artefact's default."""
    from lrmpc.planning.registry import spec

    active = {s.name for s in active_stages(ctx.config)}
    out: dict = {}
    for m in ctx.config.methods:
        for a in spec(m).artefacts:
            if a.produced_by is not None and a.produced_by[0] in active:
                out.setdefault(m, {})[a.option] = (ctx.path(*a.produced_by).resolve(), True)
            elif (default := a.default_path()) is not None:
                out.setdefault(m, {})[a.option] = (default, False)
    return out


def _flagship_config(ctx: Context) -> dict:
    from lrmpc import __version__
    from lrmpc.pipelines.flagship import FlagshipRecipe

    return {"recipe": FlagshipRecipe().to_dict(), "package_version": __version__}


def _run_flagship(ctx: Context, partial: bool) -> list[Path]:
    from lrmpc.pipelines.flagship import build_flagship

    p = ctx.progress
    p.stage_start("flagship", None, "outcome labels, then the PENN")
    trained = build_flagship(
        ctx.path("flagship", FLAGSHIP_CHECKPOINT), workers=ctx.backend.get("workers") or 1, log=p.log
    )
    return [trained.paths[k] for k in ("checkpoint", "curve_json", "curve_png")]


def _benchmark_plan(ctx: Context):
    from lrmpc.eval.runner import plan_benchmark

    c = ctx.config
    from lrmpc.planning.registry import spec

    arts = _artefacts(ctx)
    overrides = {
        m: {
            **spec(m).paper_options,
            **{opt: str(path) for opt, (path, here) in arts.get(m, {}).items() if here},
        }
        for m in c.methods
    }
    return plan_benchmark(
        list(c.methods),
        _scenarios(c),
        seed=c.seed,
        episodes=c.episodes,
        method_overrides=overrides,
        **ctx.backend,
    )


def _validate(ctx: Context) -> None:
    """Methods, scenarios and backend checked before anything is written (a method with artefacts, such
    as ``lr-mpc-paper``, is checked once they exist: resolving its config loads them)."""
    from lrmpc.eval.runner import plan_benchmark
    from lrmpc.planning.registry import PLANNERS, method_names

    c = ctx.config
    unknown = [m for m in c.methods if m not in PLANNERS]
    if unknown:
        raise ReproduceError(f"unknown method {unknown[0]!r}; known: {', '.join(method_names())}")
    plain = [m for m in c.methods if not PLANNERS[m].artefacts]
    plan_benchmark(
        plain or [next(n for n in method_names() if not PLANNERS[n].artefacts)],
        _scenarios(c),
        seed=c.seed,
        episodes=c.episodes,
        **ctx.backend,
    )


def _benchmark_config(ctx: Context) -> dict:
    """The plan's identity (method configs incl. artefact paths, full scenarios, seed), the upstream
    hashes and the digests of the artefacts' files in use; ``episodes`` is compared separately (a run
    can grow)."""
    plan = _benchmark_plan(ctx)
    weights = {
        m: {opt: file_digest(path) if path.is_file() else None for opt, (path, _) in arts.items()}
        for m, arts in _artefacts(ctx).items()
    }
    return {
        "identity": json.loads(canonical_json(plan.identity())),
        "upstream": ctx.upstream("train", "rl", "flagship"),
        "weights": weights,
    }


def _run_benchmark(ctx: Context, partial: bool) -> list[Path]:
    from lrmpc.eval.runner import CONFIG_FILE, EPISODES_FILE, BenchmarkAborted, run_benchmark

    p = ctx.progress
    plan = _benchmark_plan(ctx)
    bench = ctx.out / "benchmark"
    resume = partial and (bench / EPISODES_FILE).is_file()
    state = {"errors": 0}

    def on_start(todo, existing):
        p.stage_start(
            "benchmark",
            len(todo),
            f"{len(todo)} episode(s) to run" + (f", {len(existing)} kept from before" if existing else ""),
        )

    def on_record(rec):
        state["errors"] += rec.get("outcome") == "error"
        p.stage_advance(
            "benchmark",
            1,
            f"{rec['method']}/{rec['scenario']}/{rec['episode']}"
            + (f" ({state['errors']} error(s))" if state["errors"] else ""),
        )

    try:
        run_benchmark(plan, bench, resume=resume, on_start=on_start, on_record=on_record)
    except BenchmarkAborted as exc:
        raise ReproduceError(f"benchmark: {exc}") from exc
    return [bench / EPISODES_FILE, bench / CONFIG_FILE]


def _report_config(ctx: Context) -> dict:
    c = ctx.config
    return {
        "upstream": ctx.upstream("train", "benchmark"),
        "figure_scenario": c.figure_scenario,
        "gif_max_frames": c.gif_max_frames,
        "figure_dpi": c.figure_dpi,
    }


def _run_report(ctx: Context, partial: bool) -> list[Path]:
    from lrmpc.eval.report import write_report
    from lrmpc.pipelines.reproduce_report import write_figures, write_report_md

    p = ctx.progress
    p.stage_start("report", 3, "tables and zone figures")
    bench = ctx.out / "benchmark"
    written = [Path(w) for w in write_report(bench, paper=True)]
    p.stage_advance("report", 1, "Fig. 9 (one episode per method)")
    figs = write_figures(ctx, _benchmark_plan(ctx))
    p.stage_advance("report", 1, "report.md")
    written += figs
    # report.md shows every stage's time, this one's up to now
    wall = time.perf_counter() - ctx.stage_t0
    ctx.timings["report"] = {"status": "ran", "wall_s": wall, "total_wall_s": wall}
    written.append(write_report_md(ctx, invocation_wall=time.perf_counter() - ctx.t_start))
    return written


def _benchmark_episodes(state: str, old: dict, ctx: Context) -> str:
    """More episodes than a finished run continue it; fewer, or an interrupted run of more, start over."""
    had, want = int(old.get("episodes") or 0), ctx.config.episodes
    if state == "done" and had != want:
        return "partial" if had < want else "stale"
    if state == "partial" and had > want:
        return "stale"
    return state


STAGE_LIST = (
    Stage("collect", _collect_config, _run_collect, "collect (HR-MPC, training seed)"),
    Stage("train", _train_config, _run_train, "train-risk (PENN)"),
    Stage("rl", _rl_config, _run_rl, "train-rl (AttnRNN, PPO)"),
    Stage("flagship", _flagship_config, _run_flagship, "the flagship's PENN (outcome labels)"),
    Stage(
        "benchmark",
        _benchmark_config,
        _run_benchmark,
        "benchmark (methods x scenarios)",
        adjust=_benchmark_episodes,
        extra=lambda ctx: {"episodes": ctx.config.episodes},
    ),
    Stage("report", _report_config, _run_report, "report"),
)


def active_stages(config: ReproduceConfig) -> list[Stage]:
    optional = {"rl": config.train_rl, "flagship": config.train_flagship}
    return [s for s in STAGE_LIST if optional.get(s.name, True)]


# --------------------------------------------------------------------------------------------------
# the driver


@dataclass
class ReproduceResult:
    out: Path
    report: Path
    stages: dict  # stage -> {"status": "ran"/"skipped"/"continued", "wall_s": this invocation, "total_wall_s": ...}
    wall_s: float


def has_run(out: Path) -> bool:
    out = Path(out)
    return (out / STATE_FILE).is_file() or any((out / s / MANIFEST).is_file() for s in STAGES)


def reproduce(
    out,
    config: ReproduceConfig | None = None,
    *,
    resume: bool = False,
    fresh: bool = False,
    redo: str | None = None,
    backend: dict | None = None,
    progress: Progress | None = None,
    command: str | None = None,
) -> ReproduceResult:
    """Run every stage that is not already valid (module docstring) into ``out``; return what was done.

    ``resume``: continue/skip stages of an earlier run in ``out`` (without it, an ``out`` that holds a
    reproduction is refused); ``fresh``: remove every stage's outputs first; ``redo``: a stage name, redo
    that stage and every later one (for code changes, which no config hash sees). ``backend``: keyword
    arguments ``workers``, ``backend``, ``address``, ``max_retries`` for collection and the benchmark.
    """
    out = Path(out)
    config = config or ReproduceConfig()
    if resume and fresh:
        raise ReproduceError("--resume and --fresh exclude each other")
    if out.exists() and not out.is_dir():
        raise ReproduceError(f"--out {out} exists and is not a directory")
    if has_run(out) and not (resume or fresh):
        raise ReproduceError(
            f"{out} already holds a reproduction; use --resume to continue it (valid stages are skipped) "
            f"or --fresh to redo everything"
        )
    ctx = Context(
        out=out,
        config=config,
        backend=dict(backend or {"workers": 1}),
        progress=progress or Progress(),
        command=command,
    )
    names = [s.name for s in active_stages(config)]
    if redo is not None and redo not in names:
        raise ReproduceError(f"--redo must be one of {', '.join(names)}, got {redo!r}")
    _validate(ctx)
    out.mkdir(parents=True, exist_ok=True)
    if fresh:
        for s in STAGES:
            clear_stage(out, s)
        for name in (REPORT_FILE, STATE_FILE):
            (out / name).unlink(missing_ok=True)
    with single_thread_blas():  # inherited by every spawned worker process (see lrmpc.eval.executors)
        return _reproduce(ctx, resume=resume, fresh=fresh, redo=redo)


def _reproduce(ctx: Context, *, resume: bool, fresh: bool, redo: str | None) -> ReproduceResult:
    out, config = ctx.out, ctx.config
    ctx.t_start = time.perf_counter()
    ctx.state = _read_state(out)
    invocation = {"started": now(), "command": ctx.command, "resume": resume, "fresh": fresh}
    timings = run_stages(ctx, active_stages(config), redo=redo)
    wall = time.perf_counter() - ctx.t_start
    invocation.update(stages=timings, wall_s=wall)
    _write_state(out, config, ctx.state, invocation)
    return ReproduceResult(out=out, report=out / REPORT_FILE, stages=timings, wall_s=wall)


def _read_state(out: Path) -> dict:
    try:
        data = json.loads((out / STATE_FILE).read_text(encoding="utf-8"))
        return data if isinstance(data, dict) else {}
    except (OSError, ValueError):
        return {}


def _write_state(out: Path, config: ReproduceConfig, state: dict, invocation: dict) -> None:
    data = {
        "config": config.to_dict(),
        **provenance(libraries=()),
        "cpus": os.cpu_count(),
        "invocations": [*state.get("invocations", []), invocation],
    }
    write_atomic(out / STATE_FILE, json.dumps(data, indent=1, default=str) + "\n")
