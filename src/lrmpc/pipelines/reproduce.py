"""``lrmpc reproduce``: the paper's evaluation end to end, as a chain of skippable, resumable stages.

Stages, each in its own directory of the output ``OUT``::

    collect/    risk.npz                 HR-MPC risk dataset on the training seed (lrmpc.pipelines.collect)
    train/      penn.pt, penn.curve.*    the PENN trained on it, thresholds from its validation split
    rl/         attn_rnn.pt              (only with train_rl) AttnRNN trained with PPO (lrmpc.learning.rl)
    benchmark/  episodes.jsonl, ...      the paper's methods (registry specs with a paper name) on the
                                         four scenarios, evaluation seed 0, episodes 0..N-1
                                         (lrmpc.eval.runner); a method whose artefact an earlier stage
                                         trains (``Artefact.produced_by``: lr-mpc's checkpoint, with
                                         train_rl attn-rnn's weights) uses *this run's* file
    report/     fig9_*.png, *.gif        Fig. 9 and the LR-MPC animation; the benchmark's report.md,
                                         summary.csv and zone figures (lrmpc.eval.report.write_report)
    report.md                            the reproduction report (tables vs paper, figures, timings)
    reproduce.json                       configuration, command, commit and every invocation's timings

Skipping rules
--------------
Every stage writes ``<stage>/manifest.json`` next to its outputs: the stage's configuration (its own
options plus, for every upstream stage, that stage's config hash and output digests), its SHA-256
``config_hash``, the SHA-256 and size of every output file, its status (``running`` / ``done``) and
its wall time (summed over attempts). A stage is **skipped** when its manifest says ``done`` with the
same config hash and every listed output still has its recorded digest. Otherwise it runs; because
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

import dataclasses
import datetime as _dt
import hashlib
import json
import os
import platform
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from lrmpc.eval.executors import SINGLE_THREAD_ENV, single_thread_blas
from lrmpc.io import git_commit, provenance, write_atomic
from lrmpc.planning.registry import DEFAULT_METHOD  # the GIF's method and the Fig. 9 episode rule's

MANIFEST = "manifest.json"
STATE_FILE = "reproduce.json"
REPORT_FILE = "report.md"
STAGES = ("collect", "train", "rl", "benchmark", "report")
FIGURE_SCENARIO = "obstacle-unaware"
DATASET = "risk.npz"
CHECKPOINT = "penn.pt"
RL_WEIGHTS = "attn_rnn.pt"


def _paper_methods() -> list[str]:
    from lrmpc.planning.registry import paper_methods

    return paper_methods()


def _scenario_names() -> list[str]:
    from lrmpc.sim.scenario import SCENARIO_NAMES

    return list(SCENARIO_NAMES)


class ReproduceError(ValueError):
    """A reproduction that cannot start or continue as asked (one line, says what to do)."""


@dataclass(frozen=True)
class ReproduceConfig:
    """What the reproduction computes (every field enters some stage's config hash).

    Benchmark: ``episodes`` per (method, scenario), evaluation ``seed``, ``methods``, ``scenarios``,
    ``scenario_time_limit`` (s; None: the scenarios' own 200 s; a test option). Collection:
    ``collect_episodes`` per scenario on ``collect_seed``, ``candidates_per_step``,
    ``collect_max_steps`` (decisions per episode; None: whole episodes), ``max_samples``. PENN:
    ``max_epochs``, ``train_seed``, ``hidden``. AttnRNN: the shipped weights unless ``train_rl``
    (then ``rl_steps`` PPO timesteps). Report: ``figure_scenario`` (Fig. 9 and the GIF),
    ``gif_max_frames``, ``gif_dpi``, ``figure_dpi``.
    """

    episodes: int = 100
    seed: int = 0
    methods: tuple[str, ...] = field(default_factory=lambda: tuple(_paper_methods()))
    scenarios: tuple[str, ...] = field(default_factory=lambda: tuple(_scenario_names()))
    scenario_time_limit: float | None = None
    collect_episodes: int = 22
    collect_seed: int = 1
    candidates_per_step: int = 4
    collect_max_steps: int | None = None
    max_samples: int | None = 40_000
    max_epochs: int = 1000
    train_seed: int = 0
    hidden: int = 128
    train_rl: bool = False
    rl_steps: int = 3_000_000
    figure_scenario: str = FIGURE_SCENARIO
    gif_max_frames: int = 50
    gif_dpi: int = 48
    figure_dpi: int = 80

    def __post_init__(self):
        object.__setattr__(self, "methods", tuple(self.methods))
        object.__setattr__(self, "scenarios", tuple(self.scenarios))
        for name in ("episodes", "collect_episodes", "max_epochs", "rl_steps", "gif_max_frames"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ReproduceError(f"--{name.replace('_', '-')} must be an integer >= 1, got {v!r}")
        if self.collect_seed == self.seed:
            raise ReproduceError(f"the collection seed must differ from the evaluation seed {self.seed}")
        if self.scenario_time_limit is not None and not self.scenario_time_limit > 0:
            raise ReproduceError(f"--scenario-time-limit must be positive, got {self.scenario_time_limit}")
        if not self.methods or not self.scenarios:
            raise ReproduceError("methods and scenarios must not be empty")
        if self.figure_scenario not in self.scenarios:
            raise ReproduceError(f"figure scenario {self.figure_scenario!r} is not among the scenarios")

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["methods"], d["scenarios"] = list(self.methods), list(self.scenarios)
        return d


# --------------------------------------------------------------------------------------------------
# progress


class Progress:
    """What the stages report (the CLI draws it; the default does nothing). ``total`` may be None."""

    def stage_start(self, stage: str, total: int | None, note: str = "") -> None: ...

    def stage_advance(self, stage: str, n: int = 1, status: str = "", total: int | None = None) -> None: ...

    def stage_end(self, stage: str, note: str) -> None: ...

    def log(self, message: str) -> None: ...


# --------------------------------------------------------------------------------------------------
# manifests


def _json(obj) -> str:
    return json.dumps(obj, sort_keys=True, default=str)


def config_hash(config: dict) -> str:
    return hashlib.sha256(_json(config).encode()).hexdigest()


def file_digest(path: Path) -> dict:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return {"sha256": h.hexdigest(), "bytes": Path(path).stat().st_size}


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def read_manifest(stage_dir: Path) -> dict | None:
    try:
        data = json.loads((Path(stage_dir) / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def outputs_valid(out: Path, manifest: dict) -> bool:
    """Every output of ``manifest`` exists with its recorded digest."""
    outputs = manifest.get("outputs")
    if not isinstance(outputs, dict) or not outputs:
        return False
    for rel, want in outputs.items():
        p = Path(out) / rel
        if not p.is_file() or p.stat().st_size != want.get("bytes") or file_digest(p) != want:
            return False
    return True


def stage_state(out: Path, stage: str, chash: str) -> str:
    """``"done"`` (skip), ``"partial"`` (continue), ``"stale"`` (start over) or ``"new"`` (nothing there)."""
    m = read_manifest(Path(out) / stage)
    if m is None:
        return "new" if not (Path(out) / stage).exists() else "stale"
    if m.get("config_hash") != chash:
        return "stale"
    if m.get("status") == "done":
        return "done" if outputs_valid(out, m) else "stale"
    return "partial"


def _write_manifest(out: Path, stage: str, data: dict) -> None:
    write_atomic(Path(out) / stage / MANIFEST, json.dumps(data, indent=1, default=str) + "\n")


# --------------------------------------------------------------------------------------------------
# stages


@dataclass
class Context:
    out: Path
    config: ReproduceConfig
    backend: dict = field(default_factory=lambda: {"workers": 1})
    progress: Progress = field(default_factory=Progress)
    manifests: dict = field(default_factory=dict)  # stage -> manifest (done this invocation or skipped)

    def upstream(self, *stages: str) -> dict:
        return {
            s: {"config_hash": self.manifests[s]["config_hash"], "outputs": self.manifests[s]["outputs"]}
            for s in stages
            if s in self.manifests
        }

    def path(self, stage: str, name: str) -> Path:
        return self.out / stage / name


def _scenarios(cfg: ReproduceConfig) -> list:
    from lrmpc.sim.scenario import load_scenario

    loaded = [load_scenario(s) for s in cfg.scenarios]
    if cfg.scenario_time_limit is not None:
        loaded = [s.replace(time_limit=float(cfg.scenario_time_limit)) for s in loaded]
    return loaded


def _collect_config(ctx: Context) -> dict:
    from lrmpc import __version__
    from lrmpc.pipelines.collect import CollectConfig

    c = ctx.config
    cc = CollectConfig(candidates_per_step=c.candidates_per_step, max_steps=c.collect_max_steps)
    return {
        "collect_config": cc.to_dict(),
        "episodes": c.collect_episodes,
        "seed": c.collect_seed,
        "scenarios": list(c.scenarios),
        "max_samples": c.max_samples,
        "package_version": __version__,
    }


def _run_collect(ctx: Context, partial: bool) -> list[Path]:
    from lrmpc.pipelines.collect import CollectConfig, collect

    c, p = ctx.config, ctx.progress
    cc = CollectConfig(candidates_per_step=c.candidates_per_step, max_steps=c.collect_max_steps)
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
        first = res.errors[0]
        raise ReproduceError(
            f"collect: {len(res.errors)} episode(s) failed (e.g. {first['scenario']}/{first['episode']}: "
            f"{first['error']}); rerun with --resume to retry them"
        )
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
    """As ``lrmpc train-risk`` with its defaults (thresholds from the validation split)."""
    import numpy as np
    import torch

    from lrmpc.learning.dataset import load_dataset
    from lrmpc.learning.penn import save_checkpoint
    from lrmpc.learning.thresholds import DEFAULT_CVAR_EPS, default_thresholds
    from lrmpc.learning.train import TrainConfig, split_indices, train_header, train_penn, write_curve

    c, p = ctx.config, ctx.progress
    data_path = ctx.path("collect", DATASET)
    data = load_dataset(data_path)
    torch.set_num_threads(1)
    config = TrainConfig(max_epochs=c.max_epochs, seed=c.train_seed)
    p.stage_start("train", c.max_epochs, f"{len(data)} samples")

    def on_epoch(info):
        vals = " ".join("-" if v is None else f"{v:+.3f}" for v in info["val"])
        p.stage_advance("train", 1, f"val NLL {vals}, training {sum(info['active'])}/{len(info['active'])}")

    result = train_penn(
        data.features, data.labels, groups=data.groups, config=config, arch={"hidden": c.hidden}, on_epoch=on_epoch
    )
    header = train_header(result, config, data.meta)
    header["data"]["path"] = str(data_path)
    cap = (data.meta.get("collect_config") or {}).get("collision_label")
    collision = data.extra.get("collision")
    if collision is None:
        collision = data.labels >= cap if cap is not None else np.zeros(len(data), bool)
    _, va = split_indices(len(data), config.val_fraction, config.seed, data.groups)
    header["thresholds"] = default_thresholds(
        result.model.numpy_predictor(),
        data.features[va],
        data.labels[va],
        np.asarray(collision, bool)[va],
        collision_label=cap,
        cvar_eps=DEFAULT_CVAR_EPS,
    )
    ckpt = ctx.path("train", CHECKPOINT)
    save_checkpoint(ckpt, result.model, header, schema=data.meta["feature_schema"])
    curve_json, curve_png = ctx.path("train", "penn.curve.json"), ctx.path("train", "penn.curve.png")
    write_curve(result, curve_json, curve_png)
    s, th = result.summary, header["thresholds"]
    p.log(
        f"train: {s['epochs_run']} epoch(s) in {s['wall_s']:.1f} s; thresholds E_delta {th['jrd']:.4g}, "
        f"eps {th['cvar_eps']:g}, mu_bar {th['cvar']:.4g}"
    )
    return [ckpt, curve_json, curve_png]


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


def _benchmark_plan(ctx: Context):
    from lrmpc.eval.runner import plan_benchmark

    c = ctx.config
    overrides = {
        m: {opt: str(path) for opt, (path, here) in arts.items() if here} for m, arts in _artefacts(ctx).items()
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
    as ``lr-mpc``, is checked once they exist: resolving its config loads them)."""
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
        "identity": json.loads(_json(plan.identity())),
        "upstream": ctx.upstream("train", "rl"),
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
        "gif_dpi": c.gif_dpi,
        "figure_dpi": c.figure_dpi,
    }


def _run_report(ctx: Context, partial: bool) -> list[Path]:
    from lrmpc.eval.report import write_report

    p = ctx.progress
    p.stage_start("report", 3, "tables and zone figures")
    bench = ctx.out / "benchmark"
    written = [Path(w) for w in write_report(bench, paper=True)]
    p.stage_advance("report", 1, "Fig. 9 (one episode per method)")
    figs = _figures(ctx)
    p.stage_advance("report", 1, "report.md")
    written += figs
    return written


def _records(ctx: Context) -> list[dict]:
    from lrmpc.eval.records import EPISODES_FILE, read_records

    return read_records(ctx.out / "benchmark" / EPISODES_FILE)[0]


def figure_episode(records: list[dict], scenario: str, method: str = DEFAULT_METHOD) -> int:
    """The Fig. 9 episode: the lowest-index episode of ``scenario`` that ``method`` finished successfully
    (an episode where the comparison is informative), else 0."""
    ok = sorted(
        int(r["episode"])
        for r in records
        if r.get("scenario") == scenario and r.get("method") == method and r.get("outcome") == "success"
    )
    return ok[0] if ok else 0


def figure_times(n_steps: list[int], dt: float) -> list[float]:
    """Fig. 9's three time points: a third, two thirds and all of the *median* episode length of the
    methods (on the ``dt`` grid), so that most methods are still under way in the first panels."""
    import numpy as np

    n = float(np.median(n_steps))
    return [round(k * n / 3) * dt for k in (1, 2, 3)]


def figure_trace(method: str, scenario, seed: int, episode: int, overrides: dict, explain: bool):
    """One episode's full trace (a worker task of the report stage); ``{"error": ...}`` instead of raising."""
    try:
        from lrmpc.eval.episode import run_episode
        from lrmpc.planning.registry import make_planner

        return run_episode(make_planner(method, **overrides), scenario, seed=seed, episode=episode, explain=explain)
    except Exception as exc:  # a task turns its errors into a result (lrmpc.eval.executors)
        return {"error": f"{method}: {type(exc).__name__}: {exc}"}


def _figures(ctx: Context) -> list[Path]:
    """Fig. 9 (every method on one episode of the figure scenario at three time points) and the GIF of
    LR-MPC (or the last method) in that episode, with its explanations. The episodes run in worker
    processes like the benchmark's (same thread settings)."""
    from lrmpc.eval.executors import make_executor
    from lrmpc.eval.render import animate_episode, compare_figure

    c = ctx.config
    plan = _benchmark_plan(ctx)
    scenario = next(s for s in plan.scenarios if s.name == c.figure_scenario)
    gif_method = DEFAULT_METHOD if DEFAULT_METHOD in c.methods else c.methods[-1]
    episode = figure_episode(_records(ctx), scenario.name, gif_method)
    tasks = [(m, scenario, c.seed, episode, plan.method_overrides.get(m, {}), m == gif_method) for m in c.methods]
    results = {}
    opts = {k: v for k, v in ctx.backend.items() if k in ("workers", "address", "max_retries")}
    with make_executor(ctx.backend.get("backend", "local"), **opts) as ex:
        for i, res in ex.imap_unordered(figure_trace, tasks, on_lost=lambda t, e: {"error": f"worker lost: {e}"}):
            if isinstance(res, dict):
                raise ReproduceError(f"report: the Fig. 9 episode failed: {res['error']}")
            results[tasks[i][0]] = res
            ctx.progress.stage_advance("report", 0, f"Fig. 9: {tasks[i][0]} {res.outcome}")
    traces = {m: results[m] for m in c.methods}
    ref = traces[gif_method]
    times = figure_times([t.n_steps for t in traces.values()], ref.dt)
    fig_dir = ctx.out / "report"
    fig_dir.mkdir(parents=True, exist_ok=True)
    fig9 = compare_figure(
        traces, fig_dir / f"fig9_{scenario.name}_ep{episode}.png", times=times, panel_in=1.9, dpi=c.figure_dpi
    )
    gif = animate_episode(
        ref,
        fig_dir / f"{gif_method}_{scenario.name}_ep{episode}.gif",
        fps=6.0,
        max_frames=c.gif_max_frames,
        dpi=c.gif_dpi,
        figsize=(4.0, 4.0),
    )
    info = {
        "scenario": scenario.name,
        "seed": c.seed,
        "episode": episode,
        "times_s": times,
        "outcomes": {m: {"outcome": t.outcome, "time_s": t.time_s} for m, t in traces.items()},
        "gif_method": gif_method,
        "fig9": fig9.name,
        "gif": gif.name,
        "rule": f"lowest-index episode of {scenario.name} that {gif_method} finished successfully in the benchmark",
    }
    meta = write_atomic(fig_dir / "figures.json", json.dumps(info, indent=1) + "\n")
    return [fig9, gif, meta]


@dataclass(frozen=True)
class Stage:
    name: str
    config: Callable[[Context], dict]
    run: Callable[[Context, bool], list[Path]]
    title: str


STAGE_LIST = (
    Stage("collect", _collect_config, _run_collect, "collect (HR-MPC, training seed)"),
    Stage("train", _train_config, _run_train, "train-risk (PENN)"),
    Stage("rl", _rl_config, _run_rl, "train-rl (AttnRNN, PPO)"),
    Stage("benchmark", _benchmark_config, _run_benchmark, "benchmark (5 methods x 4 scenarios)"),
    Stage("report", _report_config, _run_report, "report"),
)


def active_stages(config: ReproduceConfig) -> list[Stage]:
    return [s for s in STAGE_LIST if s.name != "rl" or config.train_rl]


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


def _clear_stage(out: Path, stage: str) -> None:
    d = Path(out) / stage
    if d.is_dir():
        shutil.rmtree(d)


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
    ctx = Context(out=out, config=config, backend=dict(backend or {"workers": 1}), progress=progress or Progress())
    names = [s.name for s in active_stages(config)]
    if redo is not None and redo not in names:
        raise ReproduceError(f"--redo must be one of {', '.join(names)}, got {redo!r}")
    _validate(ctx)
    out.mkdir(parents=True, exist_ok=True)
    if fresh:
        for s in STAGES:
            _clear_stage(out, s)
        for name in (REPORT_FILE, STATE_FILE):
            (out / name).unlink(missing_ok=True)
    with single_thread_blas():  # inherited by every spawned worker process (see lrmpc.eval.executors)
        return _reproduce(out, config, ctx, resume=resume, fresh=fresh, redo=redo, names=names, command=command)


def _reproduce(out, config, ctx, *, resume, fresh, redo, names, command) -> ReproduceResult:
    t_start = time.perf_counter()
    started = _now()
    state = _read_state(out)
    invocation = {"started": started, "command": command, "resume": resume, "fresh": fresh, "stages": {}}
    stages_done: dict = {}
    for stage in active_stages(config):
        cfg = stage.config(ctx)
        chash = config_hash(cfg)
        st = stage_state(out, stage.name, chash)
        if redo is not None and names.index(stage.name) >= names.index(redo) and st != "new":
            st = "stale"
        old = read_manifest(out / stage.name) or {}
        if stage.name == "benchmark" and st == "done" and old.get("episodes") != config.episodes:
            # more episodes continue the finished run; fewer need a new one
            st = "partial" if int(old.get("episodes") or 0) < config.episodes else "stale"
        elif stage.name == "benchmark" and st == "partial" and int(old.get("episodes") or 0) > config.episodes:
            st = "stale"  # an interrupted run of more episodes cannot shrink
        if st == "done":
            ctx.manifests[stage.name] = old
            ctx.progress.stage_start(stage.name, 1, "")
            ctx.progress.stage_end(stage.name, f"skipped: valid for this configuration ({old.get('wall_s', 0):.0f} s)")
            stages_done[stage.name] = {"status": "skipped", "wall_s": 0.0, "total_wall_s": old.get("wall_s", 0.0)}
            invocation["stages"][stage.name] = stages_done[stage.name]
            continue
        if st == "stale":
            _clear_stage(out, stage.name)
            old = {}
        partial = st == "partial"
        (out / stage.name).mkdir(parents=True, exist_ok=True)
        previous = float(old.get("wall_s", 0.0)) if partial else 0.0
        attempts = list(old.get("attempts", [])) if partial else []
        manifest = {
            "stage": stage.name,
            "status": "running",
            "config": cfg,
            "config_hash": chash,
            "outputs": {},
            "wall_s": previous,
            "attempts": attempts + [{"started": _now(), "wall_s": None}],
        }
        if stage.name == "benchmark":
            manifest["episodes"] = config.episodes
        _write_manifest(out, stage.name, manifest)
        t0 = time.perf_counter()
        if stage.name == "report":
            # the report shows every stage's time: write it last, after its own figures (timed up to then)
            written = stage.run(ctx, partial)
            stages_done["report"] = {
                "status": "ran",
                "wall_s": time.perf_counter() - t0,
                "total_wall_s": time.perf_counter() - t0,
            }
            written.append(
                write_report_md(ctx, stages_done, state, invocation_wall=time.perf_counter() - t_start, command=command)
            )
        else:
            written = stage.run(ctx, partial)
        wall = time.perf_counter() - t0
        manifest.update(
            status="done",
            finished=_now(),
            outputs={str(Path(p).resolve().relative_to(out.resolve())): file_digest(Path(p)) for p in written},
            wall_s=previous + wall,
        )
        manifest["attempts"][-1]["wall_s"] = wall
        manifest["git_commit"] = git_commit()
        _write_manifest(out, stage.name, manifest)
        ctx.manifests[stage.name] = manifest
        stages_done[stage.name] = {
            "status": "continued" if partial else "ran",
            "wall_s": wall,
            "total_wall_s": previous + wall,
        }
        invocation["stages"][stage.name] = stages_done[stage.name]
        ctx.progress.stage_end(stage.name, f"done in {wall:.0f} s")
    wall = time.perf_counter() - t_start
    invocation["wall_s"] = wall
    _write_state(out, config, state, invocation)
    return ReproduceResult(out=out, report=out / REPORT_FILE, stages=stages_done, wall_s=wall)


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


# --------------------------------------------------------------------------------------------------
# report.md


def _fmt(v, digits=2, scale=1.0) -> str:
    return "—" if v is None else f"{v * scale:.{digits}f}"


def _md(header: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"] + [
        "| " + " | ".join(r) + " |" for r in rows
    ]


def sr_comparison(rows: list[dict], methods, scenarios) -> list[str]:
    """Markdown: SR (%) with 95% interval per method and scenario, the paper's SR next to it."""
    from lrmpc.eval.paper_values import paper_row

    by = {(r["method"], r["scenario"]): r for r in rows}
    body = []
    for m in methods:
        cells = [m]
        for s in scenarios:
            r = by.get((m, s))
            ref = paper_row(s, m)
            ours = (
                "—"
                if r is None or r.get("sr") is None
                else f"{100 * r['sr']:.0f} [{100 * r['sr_ci_low']:.0f}, {100 * r['sr_ci_high']:.0f}]"
            )
            cells.append(f"{ours} / {_fmt(ref['sr'], 0, 100) if ref else '—'}")
        body.append(cells)
    return _md(["SR % ours [95% CI] / paper"] + list(scenarios), body)


def latency_table(records: list[dict], methods) -> list[str]:
    import numpy as np

    body = []
    for m in methods:
        recs = [r for r in records if r.get("method") == m and r.get("outcome") != "error"]
        med = [r["decision_ms_median"] for r in recs if r.get("decision_ms_median") is not None]
        p95 = [r["decision_ms_p95"] for r in recs if r.get("decision_ms_p95") is not None]
        mx = [r["decision_ms_max"] for r in recs if r.get("decision_ms_max") is not None]
        steps = sum(int(r.get("n_steps", 0)) for r in recs)
        body.append(
            [
                m,
                str(len(recs)),
                str(steps),
                _fmt(float(np.median(med)) if med else None),
                _fmt(float(np.median(p95)) if p95 else None),
                _fmt(float(np.percentile(p95, 95)) if p95 else None),
                _fmt(float(max(mx)) if mx else None, 1),
            ]
        )
    return _md(
        ["Method", "Episodes", "Decisions", "median ms", "p95 ms (median ep.)", "p95 ms (p95 ep.)", "max ms"], body
    )


def fallback_table(records: list[dict], methods, scenarios) -> list[str]:
    body = []
    for m in methods:
        cells = [m]
        tot_f = tot_s = 0
        for s in scenarios:
            recs = [
                r for r in records if r.get("method") == m and r.get("scenario") == s and r.get("outcome") != "error"
            ]
            f = sum(int(r.get("n_fallbacks") or 0) for r in recs)
            n = sum(int(r.get("n_steps") or 0) for r in recs)
            tot_f, tot_s = tot_f + f, tot_s + n
            cells.append(f"{f} ({100 * f / n:.1f}%)" if n else "—")
        errs = sum(int(r.get("n_planner_errors") or 0) for r in records if r.get("method") == m)
        crashed = sum(r.get("outcome") == "error" for r in records if r.get("method") == m)
        cells += [f"{tot_f} ({100 * tot_f / tot_s:.1f}%)" if tot_s else "—", str(errs), str(crashed)]
        body.append(cells)
    return _md(["Method"] + list(scenarios) + ["all", "planner exceptions", "crashed episodes"], body)


def _bench_report_body(ctx: Context) -> list[str]:
    """The benchmark's report.md (Tables I-IV vs paper, zone tables and figures), one heading level
    down, image links pointing into ``benchmark/``."""
    import re

    text = (ctx.out / "benchmark" / "report.md").read_text(encoding="utf-8")
    lines = []
    for line in text.splitlines():
        if line.startswith("# "):
            continue
        if line.startswith("#"):
            line = "#" + line
        line = re.sub(r"\]\((zones_[^)]+\.png)\)", r"](benchmark/\1)", line)
        lines.append(line)
    return lines


def write_report_md(
    ctx: Context, stages: dict, state: dict, *, invocation_wall: float, command: str | None = None
) -> Path:
    """``OUT/report.md`` (module docstring)."""
    from lrmpc.eval.aggregate import summarize

    c, out = ctx.config, ctx.out
    records = _records(ctx)
    rows = [r for r in summarize(records) if r["n_episodes"] > 0]
    methods = [m for m in c.methods]
    scenarios = list(c.scenarios)
    fig = json.loads((out / "report" / "figures.json").read_text(encoding="utf-8"))
    train_m = ctx.manifests.get("train") or read_manifest(out / "train") or {}
    collect_m = ctx.manifests.get("collect") or read_manifest(out / "collect") or {}
    lines = [
        "# LR-MPC paper reproduction (`lrmpc reproduce`)",
        "",
        f"- command: `{command or 'lrmpc reproduce'}`",
        f"- commit: `{git_commit()}`; written {_now()}; Python {platform.python_version()}, "
        f"{platform.platform()}, {os.cpu_count()} CPU(s)",
        f"- benchmark: methods {', '.join(methods)}; scenarios {', '.join(scenarios)}; evaluation seed "
        f"{c.seed}, episodes 0..{c.episodes - 1}"
        + (f"; scenario time limit {c.scenario_time_limit:g} s" if c.scenario_time_limit else ""),
        f"- data: {c.collect_episodes} HR-MPC episodes per scenario on training seed {c.collect_seed}, "
        f"{c.candidates_per_step} candidates per step, at most {c.max_samples} samples; PENN at most "
        f"{c.max_epochs} epochs; lr-mpc uses the checkpoint trained in this run (`train/penn.pt`); attn-rnn "
        + ("weights trained in this run (`rl/attn_rnn.pt`)" if c.train_rl else "the shipped weights"),
        f"- worker processes: {ctx.backend.get('workers')} ({ctx.backend.get('backend', 'local')}), with "
        + ", ".join(f"{k}={os.environ.get(k)}" for k in SINGLE_THREAD_ENV),
        "",
        "## Stages: wall time and share",
        "",
    ]
    total = sum(float(v.get("total_wall_s") or 0.0) for v in stages.values())
    body = []
    for name, v in stages.items():
        t = float(v.get("total_wall_s") or 0.0)
        body.append([name, v["status"], f"{t:.1f}", f"{100 * t / total:.1f}%" if total else "—", f"{v['wall_s']:.1f}"])
    body.append(["total", "", f"{total:.1f}", "100%", f"{invocation_wall:.1f}"])
    lines += _md(["Stage", "this invocation", "wall s (all attempts)", "share", "wall s this invocation"], body)
    lines += [
        "",
        "A skipped stage's time is the one measured when it ran. The report stage is timed up to writing "
        "this file. Times depend on the machine's load: this machine is shared.",
        "",
        "## Success rate vs the paper",
        "",
    ]
    lines += sr_comparison(rows, methods, scenarios)
    lines += ["", "## Tables I-IV and zone ratios (Figs. 5-8)", ""]
    lines += _bench_report_body(ctx)
    lines += [
        "",
        "## Decision latency per method",
        "",
        "Wall time of each `act` call, all scenarios pooled: median over episodes of each episode's median "
        "and 95th percentile, the 95th percentile over episodes of the per-episode p95, and the largest "
        "single decision. Measured with the benchmark's worker processes sharing the machine.",
        "",
    ]
    lines += latency_table(records, methods)
    lines += [
        "",
        "## Fallbacks",
        "",
        "Decisions where the planner could not make its normal decision (count and share of all decisions): "
        "MPC fallbacks (shifted plan or brake) for the MPC methods; for lr-mpc also the filter fallbacks "
        "(no candidate passed both uncertainty filters); guard fallbacks for every method. "
        "`planner exceptions`: decisions where the planner raised (caught by the guard).",
        "",
    ]
    lines += fallback_table(records, methods, scenarios)
    summary = ((train_m.get("config") or {}), _checkpoint_summary(out / "train" / CHECKPOINT))
    lines += ["", "## PENN learning curve", ""]
    stats = (collect_m.get("config") or {}).get("collect_config")
    ckpt = summary[1]
    if ckpt:
        s, th = ckpt["summary"], ckpt["thresholds"]
        lines += [
            f"Dataset: {ckpt['samples']} samples (heuristic labels, collect config `{_json(stats)}`). "
            f"{s['epochs_run']} epochs ({s['n_train']} train / {s['n_val']} validation samples, split by "
            f"episode); best validation NLL per member "
            + ", ".join(f"{v:.3f} @ {e}" for v, e in zip(s["best_val_nll"], s["best_epoch"]))
            + f". Thresholds from the validation split: E_delta {th['jrd']:.4g}, eps {th['cvar_eps']:g}, "
            f"mu_bar {th['cvar']:.4g}.",
            "",
        ]
    lines += ["![PENN learning curve](train/penn.curve.png)", ""]
    lines += [
        f"## Fig. 9: the five methods on one {fig['scenario']} episode",
        "",
        f"Seed {fig['seed']}, episode {fig['episode']} ({fig['rule']}); time points "
        + ", ".join(f"{t:.1f} s" for t in fig["times_s"])
        + " (a third, two thirds and all of the median episode length of the methods). Outcomes: "
        + "; ".join(f"{m} {o['outcome']} at {o['time_s']:.1f} s" for m, o in fig["outcomes"].items())
        + ".",
        "",
        f"![Fig. 9](report/{fig['fig9']})",
        "",
        f"## {fig['gif_method']} in {fig['scenario']} (animation)",
        "",
        "Orange: candidate waypoints; grey crosses: rejected by the uncertainty filters; green diamond: "
        "the chosen waypoint; blue: the Multi-RRT global path; green dashed: the MPC plan.",
        "",
        f"![{fig['gif_method']} animation](report/{fig['gif']})",
        "",
    ]
    return write_atomic(out / REPORT_FILE, "\n".join(lines) + "\n")


def _checkpoint_summary(path: Path) -> dict | None:
    try:
        from lrmpc.learning.penn import load_checkpoint

        _, header = load_checkpoint(path)
    except Exception:  # the report still renders without it
        return None
    return {
        "summary": header["training"]["summary"],
        "thresholds": header["thresholds"],
        "samples": (header.get("data") or {}).get("counts", {}).get("samples")
        if isinstance((header.get("data") or {}).get("counts"), dict)
        else None,
    }


def report_files(out: Path) -> list[Path]:
    """``report.md`` and every file it links (relative paths), plus the summary, configs and manifests."""
    import re

    out = Path(out)
    text = (out / REPORT_FILE).read_text(encoding="utf-8")
    files = [out / REPORT_FILE, out / STATE_FILE]
    files += [out / m for m in re.findall(r"\]\(([^)]+)\)", text) if (out / m).is_file()]
    files += [out / "benchmark" / "summary.csv", out / "benchmark" / "config.json", out / "report" / "figures.json"]
    files += [out / s / MANIFEST for s in STAGES if (out / s / MANIFEST).is_file()]
    files += [out / "train" / "penn.curve.json"]
    return list(dict.fromkeys(f for f in files if f.is_file()))


def export_report(out: Path, dest: Path, *, records_gz: bool = True) -> list[Path]:
    """Copy :func:`report_files` (and ``benchmark/episodes.jsonl`` gzipped) into ``dest``, keeping paths.

    The stage folders in ``dest`` (``benchmark/``, ``report/``, ...) mirror this run: a file an earlier
    export left there that this run does not have (a Fig. 9 of another episode) is removed. Files
    directly in ``dest`` (e.g. a hand-written README) are never touched."""
    import gzip

    out, dest = Path(out), Path(dest)
    written = []
    for f in report_files(out):
        target = dest / f.relative_to(out)
        target.parent.mkdir(parents=True, exist_ok=True)
        written.append(write_atomic(target, f.read_bytes()))
    if records_gz and (out / "benchmark" / "episodes.jsonl").is_file():
        raw = (out / "benchmark" / "episodes.jsonl").read_bytes()
        target = dest / "benchmark" / "episodes.jsonl.gz"
        target.parent.mkdir(parents=True, exist_ok=True)
        written.append(write_atomic(target, gzip.compress(raw, mtime=0)))
    keep = {p.resolve() for p in written}
    for stage in STAGES:
        folder = dest / stage
        if folder.is_dir():
            for f in folder.rglob("*"):
                if f.is_file() and f.resolve() not in keep:
                    f.unlink()
    return written


def log_line(message: str) -> None:
    print(message, file=sys.stderr)
