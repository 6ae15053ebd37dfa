"""The ``lrmpc`` command: one sub-command per module in this package (``add_parser``/``run``)."""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# One BLAS thread per process, set before numpy is first imported (and inherited by every worker
# process): parallelism comes from worker processes, and BLAS threads on the PENN's small matrices
# oversubscribe the cores (docs/studies/tuning.md). An explicit setting in the environment wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from lrmpc import __version__  # noqa: E402 (cheap: no numpy)
from lrmpc.cli.common import CliError, config_error_message  # noqa: E402 (stdlib only)

# sub-command name -> module with ``add_parser(subparsers)`` and ``run(args) -> int``
COMMANDS = {
    "demo": "lrmpc.cli.demo",
    "scenario": "lrmpc.cli.scenario",
    "plan": "lrmpc.cli.plan",
    "report": "lrmpc.cli.report",
    "benchmark": "lrmpc.cli.benchmark",
    "figure": "lrmpc.cli.figure",
    "train-rl": "lrmpc.cli.train_rl",
    "train-risk": "lrmpc.cli.train_risk",
    "collect": "lrmpc.cli.collect",
    "reproduce": "lrmpc.cli.reproduce",
    "compare": "lrmpc.cli.compare",
    "docs": "lrmpc.cli.docs",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="lrmpc", description="Socially aware robot navigation in crowds.")
    parser.add_argument("--version", action="version", version=f"lrmpc {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in COMMANDS.values():
        importlib.import_module(module).add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one sub-command: its exit status; 2 after a user error (one line), 130 / 143 after SIGINT /
    SIGTERM (:mod:`lrmpc.interrupts`), with how to continue: ``--resume`` for the commands that have
    it, or a sub-command's own ``interrupt_hint`` default."""
    from lrmpc import interrupts

    parser = build_parser()
    args = parser.parse_args(argv)
    replaced = interrupts.install()
    try:
        return int(args.run(args) or 0)
    except (CliError, ValueError, OSError, ImportError) as exc:
        from lrmpc.checks import ConfigError

        if isinstance(exc, ConfigError):  # a config's own check, said with the command's flag
            sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
            exc = config_error_message(exc, sub.choices[args.command], getattr(args, "config_flags", None))
        message = " ".join(str(exc).split())  # always one line, whatever the message
        print(f"lrmpc {args.command}: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        hint = getattr(args, "interrupt_hint", None) or ("continue with --resume" if hasattr(args, "resume") else "")
        print(f"lrmpc {args.command}: interrupted" + (f"; {hint}" if hint else ""), file=sys.stderr)
        return interrupts.exit_code(exc)
    finally:
        interrupts.restore(replaced)


if __name__ == "__main__":
    sys.exit(main())
