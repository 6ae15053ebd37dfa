"""``lrmpc train-rl``: train the AttnRNN baseline with PPO (sb3-contrib RecurrentPPO), resumably.

Writes the final weights to ``--out`` and, in ``--run-dir`` (default: ``runs/train_rl``), a resumable
``checkpoint.pt``, ``history.json``, ``learning_curve.png`` and ``best.pt``. Needs the ``learn`` extra.
"""

from __future__ import annotations

from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("train-rl", help="train the AttnRNN policy with PPO (needs the 'learn' extra)")
    p.add_argument("--steps", type=int, required=True, help="total environment timesteps (including resumed ones)")
    p.add_argument("--out", type=Path, default=Path("models/attn_rnn.pt"), help="final weights file")
    p.add_argument("--run-dir", type=Path, default=Path("runs/train_rl"), help="checkpoint, history and curve")
    p.add_argument("--resume", action="store_true", help="continue from RUN_DIR/checkpoint.pt")
    p.add_argument("--scenarios", default="all", help="comma-separated scenario names/files, or 'all' (default)")
    p.add_argument("--n-envs", type=int, default=None, help="parallel envs (default 32)")
    p.add_argument("--vec-env", choices=("dummy", "subproc"), default=None, help="vectorisation (default dummy)")
    p.add_argument("--seed", type=int, default=None, help="training seed (default 0; env seeds are offset)")
    p.add_argument("--eval-every", type=int, default=None, help="timesteps between evaluations (default 100000)")
    p.add_argument("--eval-episodes", type=int, default=None, help="evaluation episodes per scenario (default 8)")
    p.add_argument("--max-minutes", type=float, default=None, help="wall-clock budget; stops cleanly when reached")
    p.add_argument("--torch-threads", type=int, default=None, help="torch threads (default 1)")
    p.set_defaults(run=run)


def run(args) -> int:
    import dataclasses

    try:
        from lrmpc.learning.rl import TrainConfig, train
    except ImportError as exc:
        raise ImportError(f"{exc}; install the learn extra: pip install 'lrmpc[learn]'") from exc

    if args.steps < 1:
        raise ValueError(f"--steps must be positive, got {args.steps}")
    overrides = {
        "n_envs": args.n_envs,
        "vec_env": args.vec_env,
        "seed": args.seed,
        "eval_every": args.eval_every,
        "eval_episodes": args.eval_episodes,
        "torch_threads": args.torch_threads,
    }
    if args.scenarios != "all":
        overrides["scenarios"] = tuple(s.strip() for s in args.scenarios.split(",") if s.strip())
    overrides = {k: v for k, v in overrides.items() if v is not None}
    config = None
    if args.resume:
        if overrides:
            from lrmpc.learning.rl import read_checkpoint

            ckpt = read_checkpoint(args.run_dir / "checkpoint.pt")
            config = dataclasses.replace(TrainConfig(**dict(ckpt["config"])), **overrides)
    else:
        config = TrainConfig(**overrides)
    train(
        args.steps,
        args.out,
        run_dir=args.run_dir,
        config=config,
        resume=args.resume,
        max_minutes=args.max_minutes,
        log=_log,
    )
    from lrmpc.learning.rl import write_model_card

    card = write_model_card(args.out, args.run_dir, _command(args))
    _log(f"model card {card}")
    return 0


def _command(args) -> str:
    """The command line equivalent to ``args`` (for the model card)."""
    import shlex

    words = ["lrmpc", "train-rl", "--steps", str(args.steps), "--out", str(args.out), "--run-dir", str(args.run_dir)]
    for flag in (
        "scenarios",
        "n_envs",
        "vec_env",
        "seed",
        "eval_every",
        "eval_episodes",
        "max_minutes",
        "torch_threads",
    ):
        value = getattr(args, flag)
        if value is not None and not (flag == "scenarios" and value == "all"):
            words += ["--" + flag.replace("_", "-"), str(value)]
    if args.resume:
        words.append("--resume")
    return shlex.join(words)


def _log(line: str) -> None:
    import time

    print(f"[{time.strftime('%H:%M:%S')}] {line}", flush=True)
