"""``lrmpc train-risk --data data/risk.npz --out models/penn.pt``: train the PENN risk ensemble (Sec. IV-A).

Writes, next to ``--out``, the checkpoint and its learning curve (:mod:`lrmpc.pipelines.train_risk`,
which ``lrmpc reproduce`` also runs); the thresholds come from the options or from the validation
split. Progress (epochs, each member's validation NLL, members still training) goes to stderr.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from lrmpc.learning.thresholds import DEFAULT_CVAR_EPS
from lrmpc.learning.train_config import TrainConfig


def add_parser(sub) -> None:
    p = sub.add_parser(
        "train-risk",
        help="train the PENN risk ensemble on a collected dataset",
        description="Train the PENN risk ensemble as the paper's Sec. IV-A (Gaussian NLL, Adam 1e-4, "
        "ReduceLROnPlateau 0.5/5, early stopping 10, batch 256, 5%% input noise), every member independently.",
    )
    p.add_argument(
        "--data",
        type=Path,
        required=True,
        action="append",
        help="dataset written by 'lrmpc collect' (an .npz, or a directory: memory-mapped, trained on block by "
        "block, for data larger than the memory); repeat it to train on several at once (e.g. HR-MPC-driven data "
        "plus data collected with --driver lr-mpc; merged in memory, or, when one is a directory, block by block "
        "into a temporary directory next to --out), each one's episodes kept apart in the split",
    )
    p.add_argument("--out", type=Path, required=True, help="checkpoint path, e.g. models/penn.pt")
    p.add_argument(
        "--seed",
        type=int,
        default=TrainConfig.seed,
        help="seed for split, initialisation, shuffling, noise (default %(default)s)",
    )
    p.add_argument(
        "--max-epochs", type=int, default=TrainConfig.max_epochs, help="at most this many epochs (default %(default)s)"
    )
    p.add_argument(
        "--lr", type=float, default=TrainConfig.lr, help="Adam learning rate (default %(default)g, the paper's)"
    )
    p.add_argument(
        "--val-fraction",
        type=float,
        default=TrainConfig.val_fraction,
        help="validation share of samples/groups (default %(default)g)",
    )
    p.add_argument(
        "--hidden", type=int, default=None, help="hidden layer width (default: lrmpc.learning.penn.PENNConfig.hidden)"
    )
    p.add_argument(
        "--ensemble-size",
        type=int,
        default=None,
        help="ensemble members m (default: lrmpc.learning.penn.PENNConfig.ensemble_size)",
    )
    p.add_argument(
        "--batch-size",
        type=int,
        default=TrainConfig.batch_size,
        help="minibatch size (default %(default)s, the paper's)",
    )
    p.add_argument(
        "--patience",
        type=int,
        default=TrainConfig.patience,
        help="early stopping: epochs without a validation gain (default %(default)s)",
    )
    _loss_arguments(p)
    _threshold_arguments(p)
    p.set_defaults(run=run)


def _loss_arguments(p) -> None:
    """The loss's options (spread, beta-NLL, ranking) and how the rows are read."""
    p.add_argument(
        "--no-spread",
        action="store_true",
        help="ignore the rollouts' spread (label_std) of outcome data and fit the mean labels only",
    )
    p.add_argument(
        "--beta-nll",
        type=float,
        default=TrainConfig.beta_nll,
        help="beta of the beta-NLL loss (Seitzer et al. 2022), in [0, 1]: each sample's NLL weighted by its "
        "predicted variance^beta, so the mean is fitted where the variance is large too (default 0: the plain NLL)",
    )
    p.add_argument(
        "--rank-weight",
        type=float,
        default=TrainConfig.rank_weight,
        help="weight of a listwise ranking loss over each decision's candidates (ListNet) added to the NLL; "
        "needs data with every candidate of a decision (collect --candidates-per-step 0) (default 0: off)",
    )
    p.add_argument(
        "--rank-temperature",
        type=float,
        default=TrainConfig.rank_temperature,
        help="temperature of the ranking loss's softmax, label units (default %(default)g)",
    )
    p.add_argument(
        "--stream-rows",
        type=int,
        default=None,
        help="read the training rows from the dataset this many at a time instead of all at once "
        "(default: lrmpc.learning.dataset.STREAM_ROWS for a single dataset directory, else all in memory; "
        "not with --rank-weight)",
    )
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")


def _threshold_arguments(p) -> None:
    """The uncertainty filters' thresholds stored in the checkpoint."""
    p.add_argument(
        "--jrd-threshold",
        type=float,
        default=None,
        help="epistemic threshold E_delta stored in the checkpoint (default: p99.5 of the validation JRD)",
    )
    p.add_argument(
        "--cvar-eps", type=float, default=DEFAULT_CVAR_EPS, help="CVaR tail level eps stored (default %(default)g)"
    )
    p.add_argument(
        "--cvar-threshold",
        type=float,
        default=None,
        help="aleatoric threshold mu_bar stored (default: p95 of the validation worst-case CVaR of "
        "non-colliding candidates)",
    )


def run(args) -> int:
    from lrmpc.cli.common import CliError
    from lrmpc.learning.dataset import load_dataset, merge_datasets

    _train_config(args, None)  # its checks first (the stream is checked below, against --batch-size)
    if args.threads < 1:
        raise CliError(f"--threads must be >= 1, got {args.threads}")
    if args.stream_rows is not None and args.stream_rows < args.batch_size:
        raise CliError(f"--stream-rows must be >= --batch-size ({args.batch_size}), got {args.stream_rows}")
    for flag, value in (("--hidden", args.hidden), ("--ensemble-size", args.ensemble_size)):
        if value is not None and value < 1:
            raise CliError(f"{flag} must be >= 1, got {value}")
    if not 0 < args.cvar_eps < 1:
        raise CliError(f"--cvar-eps must be in (0, 1), got {args.cvar_eps}")
    if args.out.exists() and args.out.is_dir():
        raise CliError(f"--out {args.out} is a directory; give a file path such as {args.out / 'penn.pt'}")
    if args.stream_rows is not None and args.rank_weight:
        raise CliError("--stream-rows cannot be combined with --rank-weight (the ranking term needs whole decisions)")
    sources = [load_dataset(p) for p in args.data]  # all checks first
    names = [str(p) for p in args.data]
    if len(sources) > 1 and any(d.mapped for d in sources) and not args.rank_weight:
        # several sources, one of them larger than memory, perhaps: merged block by block on disk next to --out
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=args.out.parent, prefix=f".{args.out.name}.data-") as tmp:
            return _train(args, merge_datasets(sources, names, out=Path(tmp) / "merged"), names)
    return _train(args, merge_datasets(sources, names), names)


def _train_config(args, stream: int | None) -> TrainConfig:
    """The recipe of the options (its own checks refuse a bad value; the CLI names the flag)."""
    return TrainConfig(
        lr=args.lr,
        max_epochs=args.max_epochs,
        val_fraction=args.val_fraction,
        seed=args.seed,
        batch_size=args.batch_size,
        patience=args.patience,
        beta_nll=args.beta_nll,
        rank_weight=args.rank_weight,
        rank_temperature=args.rank_temperature,
        stream_rows=stream,
    )


def _train(args, data, names: list[str]) -> int:
    from lrmpc.learning.dataset import STREAM_ROWS

    data_names = ", ".join(names)
    if args.stream_rows is not None:
        stream = args.stream_rows
    else:  # a mapped dataset trained with the ranking term is read into memory
        stream = STREAM_ROWS if data.mapped and not args.rank_weight else None

    from lrmpc.pipelines.train_risk import train_risk

    config = _train_config(args, stream)
    print(
        f"train: {len(data)} samples x {data.features.shape[1]} features from {data_names} "
        f"(labels: {data.meta.get('label_kind')}), {args.threads} thread(s)"
        + (f", read {stream} rows at a time" if stream else ""),
        file=sys.stderr,
    )
    progress = _Progress(config.max_epochs)
    with progress:
        trained = train_risk(
            data,
            args.out,
            config=config,
            hidden=args.hidden,
            ensemble_size=args.ensemble_size,
            threads=args.threads,
            cvar_eps=args.cvar_eps,
            jrd_threshold=args.jrd_threshold,
            cvar_threshold=args.cvar_threshold,
            data_path=str(args.data[0]) if len(args.data) == 1 else [str(p) for p in args.data],
            spread=not args.no_spread,
            on_epoch=progress.update,
        )
    th = trained.header["thresholds"]
    print(
        f"thresholds: E_delta {th['jrd']:.4g}, eps {th['cvar_eps']:g}, mu_bar {th['cvar']:.4g} "
        f"(validation pass rate of non-colliding candidates {th['stats']['pass_rate_safe']})",
        file=sys.stderr,
    )
    s = trained.result.summary
    members = ", ".join(
        f"#{e}: best {s['best_val_nll'][e]:.4f} @ epoch {s['best_epoch'][e]}" for e in range(len(s["best_epoch"]))
    )
    print(f"trained {s['epochs_run']} epoch(s) in {s['wall_s']:.1f} s; validation NLL {members}")
    for key in ("checkpoint", "curve_json", "curve_png"):
        print(trained.paths[key])
    return 0


class _Progress:
    """A rich bar over epochs with each member's validation NLL (on stderr); log lines when not a terminal."""

    def __init__(self, max_epochs: int):
        from lrmpc.cli.common import stderr_progress

        self.console, self.progress = stderr_progress("epoch")
        self.task = self.progress.add_task("train", total=max_epochs, status="")

    def __enter__(self):
        self.progress.__enter__()
        return self

    def __exit__(self, *exc):
        return self.progress.__exit__(*exc)

    def update(self, info: dict) -> None:
        vals = " ".join("  -   " if v is None else f"{v:+.3f}" for v in info["val"])
        n_active = sum(info["active"])
        status = f"val NLL {vals}  training {n_active}/{len(info['active'])}"
        self.progress.update(self.task, completed=info["epoch"] + 1, status=status)
        if not self.console.is_terminal and ((info["epoch"] + 1) % 10 == 0 or n_active == 0):
            print(f"train: epoch {info['epoch'] + 1}: {status}", file=sys.stderr)
