"""``OUT/report.md`` of ``lrmpc reproduce`` and its export: the success rate next to the paper's, the
benchmark's own report (Tables I-IV, zone ratios), decision latency, fallbacks, the PENN learning
curve, Fig. 9 and the animation, and every stage's wall time."""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path

from lrmpc.eval.executors import SINGLE_THREAD_ENV
from lrmpc.eval.report import _fmt, _md_table, sr_table  # the benchmark report's cell and table format
from lrmpc.io import git_commit, write_atomic
from lrmpc.pipelines.engine import MANIFEST, canonical_json, now, read_manifest
from lrmpc.pipelines.reproduce_config import (
    CHECKPOINT,
    REPORT_FILE,
    STAGES,
    STATE_FILE,
    Context,
    ReproduceError,
    figure_episode,
    figure_times,
)
from lrmpc.pipelines.reproduce_config import records as benchmark_records
from lrmpc.planning.registry import DEFAULT_METHOD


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
    return _md_table(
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
    return _md_table(["Method"] + list(scenarios) + ["all", "planner exceptions", "crashed episodes"], body)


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


def write_report_md(ctx: Context, *, invocation_wall: float) -> Path:
    """``OUT/report.md`` (module docstring); ``invocation_wall``: s since this invocation started."""
    from lrmpc.eval.aggregate import summarize

    c, out = ctx.config, ctx.out
    records = benchmark_records(ctx)
    rows = [r for r in summarize(records) if r["n_episodes"] > 0]
    methods = [m for m in c.methods]
    scenarios = list(c.scenarios)
    fig = json.loads((out / "report" / "figures.json").read_text(encoding="utf-8"))
    collect_m = ctx.manifests.get("collect") or read_manifest(out / "collect") or {}
    lines = _run_lines(ctx) + ["", "## Stages: wall time and share", ""]
    lines += _stage_table(ctx.timings, invocation_wall)
    lines += [
        "",
        "A skipped stage's time is the one measured when it ran. The report stage is timed up to writing "
        "this file. Times depend on the machine's load: this machine is shared.",
        "",
        "## Success rate vs the paper",
        "",
    ]
    lines += sr_table(rows, methods, scenarios)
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
        "MPC fallbacks (shifted plan or brake) for the MPC methods; for lr-mpc-paper and lr-mpc also the filter fallbacks "
        "(no candidate passed both uncertainty filters); guard fallbacks for every method. "
        "`planner exceptions`: decisions where the planner raised (caught by the guard).",
        "",
    ]
    lines += fallback_table(records, methods, scenarios)
    lines += _penn_lines(out, collect_m)
    lines += _figure_lines(fig)
    return write_atomic(out / REPORT_FILE, "\n".join(lines) + "\n")


def _run_lines(ctx: Context) -> list[str]:
    """The report's title and what was run: command, commit, machine, benchmark, data, workers."""
    c = ctx.config
    return [
        "# LR-MPC paper reproduction (`lrmpc reproduce`)",
        "",
        f"- command: `{ctx.command or 'lrmpc reproduce'}`",
        f"- commit: `{git_commit()}`; written {now()}; Python {platform.python_version()}, "
        f"{platform.platform()}, {os.cpu_count()} CPU(s)",
        f"- benchmark: methods {', '.join(c.methods)}; scenarios {', '.join(c.scenarios)}; evaluation seed "
        f"{c.seed}, episodes 0..{c.episodes - 1}"
        + (f"; scenario time limit {c.scenario_time_limit:g} s" if c.scenario_time_limit else ""),
        f"- data: {c.collect_episodes} HR-MPC episodes per scenario on training seed {c.collect_seed}, "
        f"{c.candidates_per_step} candidates per step, at most {c.max_samples} samples; PENN at most "
        f"{c.max_epochs} epochs; lr-mpc-paper uses the checkpoint trained in this run (`train/penn.pt`); attn-rnn "
        + ("weights trained in this run (`rl/attn_rnn.pt`)" if c.train_rl else "the shipped weights"),
        f"- worker processes: {ctx.backend.get('workers')} ({ctx.backend.get('backend', 'local')}), with "
        + ", ".join(f"{k}={os.environ.get(k)}" for k in SINGLE_THREAD_ENV),
    ]


def _stage_table(stages: dict, invocation_wall: float) -> list[str]:
    """Every stage's status and wall time (all attempts, share, this invocation)."""
    total = sum(float(v.get("total_wall_s") or 0.0) for v in stages.values())
    body = []
    for name, v in stages.items():
        t = float(v.get("total_wall_s") or 0.0)
        body.append([name, v["status"], f"{t:.1f}", f"{100 * t / total:.1f}%" if total else "—", f"{v['wall_s']:.1f}"])
    body.append(["total", "", f"{total:.1f}", "100%", f"{invocation_wall:.1f}"])
    return _md_table(["Stage", "this invocation", "wall s (all attempts)", "share", "wall s this invocation"], body)


def _penn_lines(out: Path, collect_m: dict) -> list[str]:
    """The PENN section: its dataset, epochs, validation NLL, thresholds and learning curve."""
    lines: list[str] = []
    lines += ["", "## PENN learning curve", ""]
    stats = (collect_m.get("config") or {}).get("collect_config")
    ckpt = _checkpoint_summary(out / "train" / CHECKPOINT)
    if ckpt:
        s, th = ckpt["summary"], ckpt["thresholds"]
        lines += [
            f"Dataset: {ckpt['samples']} samples (heuristic labels, collect config `{canonical_json(stats)}`). "
            f"{s['epochs_run']} epochs ({s['n_train']} train / {s['n_val']} validation samples, split by "
            f"episode); best validation NLL per member "
            + ", ".join(f"{v:.3f} @ {e}" for v, e in zip(s["best_val_nll"], s["best_epoch"]))
            + f". Thresholds from the validation split: E_delta {th['jrd']:.4g}, eps {th['cvar_eps']:g}, "
            f"mu_bar {th['cvar']:.4g}.",
            "",
        ]
    lines += ["![PENN learning curve](train/penn.curve.png)", ""]
    return lines


def _figure_lines(fig: dict) -> list[str]:
    """Fig. 9 and the animation (``figures.json``'s record of them)."""
    lines: list[str] = []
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
    return lines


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


def write_figures(ctx: Context, plan) -> list[Path]:
    """Fig. 9 (every method on one episode of the figure scenario at three time points) and the GIF of
    LR-MPC (or the last method) in that episode, with its explanations. The episodes run in worker
    processes like the benchmark's (same thread settings); ``plan``: the benchmark's
    :class:`~lrmpc.eval.runner.BenchmarkPlan` (scenarios and method overrides)."""
    from lrmpc.eval.render import animate_episode, compare_figure
    from lrmpc.pipelines.figures import FigureEpisodeError, episode_traces

    c = ctx.config
    scenario = next(s for s in plan.scenarios if s.name == c.figure_scenario)
    gif_method = DEFAULT_METHOD if DEFAULT_METHOD in c.methods else c.methods[-1]
    episode = figure_episode(benchmark_records(ctx), scenario.name, gif_method)
    try:
        traces = episode_traces(
            c.methods,
            scenario,
            seed=c.seed,
            episode=episode,
            overrides=plan.method_overrides,
            explain=[gif_method],
            backend=ctx.backend,
            on_trace=lambda m, t: ctx.progress.stage_advance("report", 0, f"Fig. 9: {m} {t.outcome}"),
        )
    except FigureEpisodeError as exc:
        raise ReproduceError(f"report: {exc}") from exc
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
