"""``lrmpc reproduce --out runs/paper [--episodes 100] [--workers N] [--resume] [--fresh] [--train-rl] [--train-flagship]``:
the paper's evaluation end to end (collect -> train-risk -> benchmark -> report), see
:mod:`lrmpc.pipelines.reproduce` for the stages and the rules by which they are skipped or continued."""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

from lrmpc.cli.common import add_backend_arguments, backend_options, stderr_progress
from lrmpc.pipelines.reproduce import STAGES, ReproduceConfig

#: ReproduceConfig fields settable by hidden options (``--collect-episodes`` ...) and their types.
HIDDEN_OPTIONS = {
    "collect_episodes": int,
    "collect_max_steps": int,
    "candidates_per_step": int,
    "max_samples": int,
    "max_epochs": int,
    "scenario_time_limit": float,
    "rl_steps": int,
    "gif_max_frames": int,
}


def add_parser(sub) -> None:
    p = sub.add_parser(
        "reproduce",
        help="reproduce the paper's evaluation end to end (collect, train, benchmark, report)",
        description="Collect the PENN's data with HR-MPC on a training seed, train the PENN, benchmark orca, sf, "
        "attn-rnn, hr-mpc and lr-mpc-paper (with the PENN trained here) and the flagship lr-mpc on the four "
        "scenarios with evaluation seed 0, "
        "and write OUT/report.md (Tables I-IV vs the paper, zone figures, Fig. 9, latency, fallbacks, the "
        "learning curve, an animation, each stage's wall time). Each stage keeps a manifest with a config hash "
        "next to its outputs: with --resume, valid stages are skipped and an interrupted one continues.",
    )
    p.add_argument("--out", type=Path, default=Path("runs/paper"), help="output directory (default runs/paper)")
    p.add_argument(
        "--episodes",
        type=int,
        default=ReproduceConfig.episodes,
        help="benchmark episodes per method and scenario (default %(default)s)",
    )
    p.add_argument("--resume", action="store_true", help="continue the reproduction in --out (skip valid stages)")
    p.add_argument("--fresh", action="store_true", help="remove every stage's outputs in --out and redo all")
    p.add_argument(
        "--redo",
        choices=STAGES,
        default=None,
        help="with --resume: redo this stage and every later one (e.g. after changing a planner's code)",
    )
    p.add_argument(
        "--train-rl", action="store_true", help="train AttnRNN with PPO here instead of using the shipped weights"
    )
    p.add_argument(
        "--train-flagship",
        action="store_true",
        help="rebuild the flagship lr-mpc's PENN by its recipe (lrmpc.pipelines.flagship; run from the "
        "repository root: it reads the recorded scenes of docs/scenarios/) instead of using the shipped one",
    )
    add_backend_arguments(p, default_workers=2)
    h = argparse.SUPPRESS  # smaller runs (tests, quick looks); they enter the stages' config hashes
    for name, kind in HIDDEN_OPTIONS.items():  # default None: ReproduceConfig's own default
        p.add_argument(f"--{name.replace('_', '-')}", type=kind, default=None, help=h)
    p.add_argument("--scenarios", default="all", help=h)
    p.add_argument("--methods", default=None, help=h)  # default: the paper's methods (the registry's)
    p.add_argument("--export", type=Path, default=None, help=h)  # copy the report and its files there
    p.set_defaults(run=run)


def _csv(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def config_from_args(args):
    from lrmpc.pipelines.reproduce import FIGURE_SCENARIO, ReproduceConfig
    from lrmpc.sim.scenario import SCENARIO_NAMES

    scenarios = list(SCENARIO_NAMES) if args.scenarios.strip() == "all" else _csv(args.scenarios)
    kwargs = {}
    if FIGURE_SCENARIO not in scenarios and scenarios:
        kwargs["figure_scenario"] = scenarios[-1]
    kwargs.update({k: getattr(args, k) for k in HIDDEN_OPTIONS if getattr(args, k) is not None})
    if args.methods is not None:
        kwargs["methods"] = tuple(_csv(args.methods))
    return ReproduceConfig(
        episodes=args.episodes,
        scenarios=tuple(scenarios),
        train_rl=args.train_rl,
        train_flagship=args.train_flagship,
        **kwargs,
    )


def command_line(argv: list[str] | None = None) -> str:
    words = ["lrmpc"] + list(sys.argv[1:] if argv is None else argv)
    return " ".join(shlex.quote(w) for w in words)


def run(args) -> int:
    from lrmpc.pipelines.reproduce import active_stages, reproduce
    from lrmpc.pipelines.reproduce_report import export_report

    config = config_from_args(args)
    if args.resume and args.fresh:
        from lrmpc.cli.common import CliError

        raise CliError("--resume and --fresh exclude each other")
    progress = StageProgress([s.name for s in active_stages(config)], {s.name: s.title for s in active_stages(config)})
    t0 = time.perf_counter()
    try:
        with progress:
            result = reproduce(
                args.out,
                config,
                resume=args.resume,
                fresh=args.fresh,
                redo=args.redo,
                backend=backend_options(args),
                progress=progress,
                command=command_line(),
            )
    except KeyboardInterrupt as exc:
        from lrmpc import interrupts

        print(
            f"lrmpc reproduce: interrupted after {time.perf_counter() - t0:.0f} s; finished work is kept in "
            f"{args.out}, continue with: lrmpc reproduce --out {args.out} --resume",
            file=sys.stderr,
        )
        return interrupts.exit_code(exc)
    total = sum(v["total_wall_s"] for v in result.stages.values())
    for name, v in result.stages.items():
        share = 100 * v["total_wall_s"] / total if total else 0.0
        print(f"{name:<10} {v['status']:<9} {v['total_wall_s']:8.1f} s  {share:5.1f}%")
    print(f"wall time {result.wall_s:.1f} s this invocation; stage total {total:.1f} s")
    print(f"report: {result.report}")
    if args.export is not None:
        written = export_report(args.out, args.export)
        size = sum(p.stat().st_size for p in written)
        print(f"exported {len(written)} file(s), {size / 1e6:.2f} MB, to {args.export}")
    return 0


class StageProgress:
    """One rich display for all stages (a bar per stage, on stderr); log lines when stderr is not a terminal."""

    def __init__(self, stages: list[str], titles: dict[str, str]):
        self.console, self.progress = stderr_progress("{task.description:<38}")
        self.live = self.console.is_terminal
        self.titles = titles
        self.tasks = {s: self.progress.add_task(titles.get(s, s), total=None, start=False, status="") for s in stages}
        self.counts: dict[str, list] = {}

    def __enter__(self):
        self.progress.__enter__()
        return self

    def __exit__(self, *exc):
        return self.progress.__exit__(*exc)

    def stage_start(self, stage: str, total, note: str = "") -> None:
        task = self.tasks[stage]
        self.progress.reset(task, total=total, completed=0, status=note)
        self.progress.start_task(task)
        self.counts[stage] = [0, total, time.perf_counter(), 0]
        if not self.live and note:
            print(f"{stage}: {note}", file=sys.stderr)

    def stage_advance(self, stage: str, n: int = 1, status: str = "", total=None) -> None:
        task = self.tasks[stage]
        self.progress.update(task, advance=n, status=status, **({"total": total} if total is not None else {}))
        c = self.counts.setdefault(stage, [0, None, time.perf_counter(), 0])
        c[0] += n
        if not self.live:
            tot = c[1]
            step = max(1, (tot or 10) // 10)
            if n == 0 or c[0] - c[3] >= step or (tot and c[0] >= tot):
                c[3] = c[0]
                done = f"{c[0]}/{tot}" if tot else f"{c[0]}"
                print(f"{stage}: {done} {status} ({time.perf_counter() - c[2]:.0f} s)", file=sys.stderr)

    def stage_end(self, stage: str, note: str) -> None:
        task = self.tasks[stage]
        t = self.progress.tasks[task]
        total = t.total if t.total is not None else max(t.completed, 1)
        self.progress.update(task, total=total, completed=total, status=note)
        self.progress.stop_task(task)
        if not self.live:
            print(f"{stage}: {note}", file=sys.stderr)

    def log(self, message: str) -> None:
        if self.live:
            self.progress.console.print(message, highlight=False, markup=False)
        else:
            print(message, file=sys.stderr)
