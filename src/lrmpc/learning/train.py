"""Training the PENN exactly as the paper's Sec. IV-A, with every member trained independently.

Recipe (defaults of :class:`TrainConfig`): Gaussian NLL; Adam, learning rate 1e-4;
ReduceLROnPlateau on the validation loss (factor 0.5, patience 5); early stopping after 10 epochs
without a validation-loss improvement; batch size 256; at most 1000 epochs; 5% i.i.d. Gaussian
noise on the inputs, drawn fresh for every batch. The inputs are standardised with scalers fitted
on the training split only, so "5%" is a noise std of 0.05 training standard deviations per
feature. Losses and the learning curve are in normalised target units (NLL per sample, the
constant ``0.5 log 2 pi`` dropped). ``beta_nll`` > 0 trains (and early-stops) on the beta-NLL
instead (:meth:`~lrmpc.learning.penn.PENN.nll`; Seitzer et al., ICLR 2022). ``rank_weight`` > 0
adds a listwise ranking term over the candidates of each decision (:func:`listwise_loss`, ListNet,
Cao et al., ICML 2007) and then batches whole decisions (each member its own order of decisions).

Data larger than the memory (``stream_rows``, for a memory-mapped dataset directory,
:mod:`lrmpc.learning.dataset`): the training rows are read in blocks of ``stream_rows`` rows (the
split's rows in file order, so a block is a near-contiguous read), the blocks in a fresh random order
every epoch and each member its own permutation within a block; the scalers come from one pass over
the blocks (Chan et al.'s pairwise update of mean and variance). Only one block, the labels and the
validation split are in memory.

How the members stay independent although they share one batched layer
-----------------------------------------------------------------------
- *Initialisation*: every member's slice of every ``E x in x out`` weight is its own random draw.
- *Data order*: each epoch every member gets its own permutation of the training split (or, with
  ``bootstrap=True``, its own resample with replacement); batch ``b`` of member ``e`` is rows
  ``perm_e[256 b : 256 (b + 1)]``, gathered into one ``E x B x D`` tensor; the input noise is drawn
  independently for each member's copy.
- *Loss and gradients*: the model returns one NLL per member ``(E,)``; we back-propagate their sum.
  Member ``e``'s parameters are the slices ``[e]`` of the stacked tensors and only member ``e``'s
  loss depends on them, so the gradient of slice ``e`` is exactly that of member ``e``'s own loss.
- *Optimiser and scheduler*: :class:`~lrmpc.learning.ensemble_adam.EnsembleAdam` is Adam (the
  same update as ``torch.optim.Adam``, tested against it) over tensors whose leading dimension is
  the member, with a *per-member* learning rate, step count and moment estimates. Each member has its own
  ``torch.optim.lr_scheduler.ReduceLROnPlateau`` (driving a one-parameter placeholder optimiser
  whose learning rate we read back), stepped on that member's validation loss.
- *Early stopping*: each member keeps a snapshot of its own slices at its best validation epoch.
  When a member has gone ``patience`` epochs without improving it is *frozen*: it still rides
  along in the batched forward pass but its updates and Adam state are masked, so it stays at its
  snapshot. Training ends when every member is frozen or at ``max_epochs``; each member is then
  restored to its own best snapshot.

Deterministic given ``seed`` (all randomness comes from ``torch.Generator``s seeded from it and a
numpy ``default_rng`` for the split) for a fixed torch build and thread count.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from lrmpc.learning.ensemble_adam import EnsembleAdam
from lrmpc.learning.penn import PENN, PENNConfig, gaussian_nll
from lrmpc.learning.train_config import TrainConfig  # noqa: F401  (re-exported: the recipe's home)


@dataclass
class TrainResult:
    """The trained model (each member at its best epoch), the learning curve and a summary (plain data)."""

    model: PENN
    curve: dict
    summary: dict


def block_moments(x, rows: np.ndarray, block: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-column mean and population std (float64, ``(D,)``) of ``x[rows]`` (``x`` ``(S, D)``, e.g.
    memory-mapped), reading ``block`` rows at a time: each block's mean and sum of squared deviations
    merged into the running ones (Chan, Golub and LeVeque 1979)."""
    n, mean, m2 = 0, np.zeros(x.shape[1]), np.zeros(x.shape[1])
    for s in range(0, len(rows), block):
        xb = np.asarray(x[rows[s : s + block]], np.float64)
        nb, mb = len(xb), xb.mean(axis=0)
        delta, total = mb - mean, n + nb
        mean = mean + delta * (nb / total)
        xb -= mb  # in place: one float64 copy of the block at a time
        m2 = m2 + np.square(xb, out=xb).sum(axis=0) + delta**2 * (n * nb / total)
        n = total
    return mean, np.sqrt(m2 / max(n, 1))


def split_indices(n: int, val_fraction: float, seed: int, groups=None) -> tuple[np.ndarray, np.ndarray]:
    """Train and validation row indices; by group (no group on both sides) when ``groups`` is given."""
    rng = np.random.default_rng(seed)
    if groups is None:
        perm = rng.permutation(n)
        n_val = min(n - 1, max(1, round(val_fraction * n)))
        return np.sort(perm[n_val:]), np.sort(perm[:n_val])
    groups = np.asarray(groups)
    uniq = rng.permutation(np.unique(groups))
    if len(uniq) < 2:
        raise ValueError("need at least 2 groups to split train/validation by group")
    n_val = min(len(uniq) - 1, max(1, round(val_fraction * len(uniq))))
    is_val = np.isin(groups, uniq[:n_val])
    return np.flatnonzero(~is_val), np.flatnonzero(is_val)


def listwise_loss(mean: torch.Tensor, y: torch.Tensor, decision: torch.Tensor, temperature: float) -> torch.Tensor:
    """Per-member listwise ranking loss ``(E,)`` (ListNet, Cao et al. ICML 2007) of ``E x B`` predicted
    means against targets ``y`` (``E x B`` or ``B``), the rows grouped by ``decision`` ids (same shape
    as ``y``; the rows of one decision need not be adjacent).

    Per decision ``d`` of member ``e``: the cross-entropy ``H(p, q) = -sum_i p_i log q_i`` between the
    target's and the prediction's softmax of the *negated* risk, ``p = softmax(-y / T)``, ``q =
    softmax(-mean / T)`` over the decision's rows (so it only scores the ordering within a decision: a
    shift of all of a decision's predictions leaves it unchanged). Weighted by the decision's share of
    the member's rows. ``temperature`` ``T`` in the units of ``mean`` and ``y``; the target side gets no
    gradient."""
    e, b = mean.shape
    y = y.expand(e, b) if y.ndim == 1 else y
    dec = decision.expand(e, b) if decision.ndim == 1 else decision
    member = torch.arange(e).unsqueeze(1).expand(e, b)
    _, k = torch.unique(torch.stack([member.reshape(-1), dec.reshape(-1)]), dim=1, return_inverse=True)
    n_seg = int(k.max()) + 1
    size = torch.zeros(n_seg, dtype=mean.dtype).index_add_(0, k, torch.ones_like(k, dtype=mean.dtype))

    def segment_logsumexp(v):
        peak = torch.full((n_seg,), -torch.inf, dtype=v.dtype).scatter_reduce(0, k, v.detach(), "amax")
        return torch.log(torch.zeros(n_seg, dtype=v.dtype).index_add(0, k, torch.exp(v - peak[k]))) + peak

    pred = -mean.reshape(-1) / temperature
    target = (-y.reshape(-1) / temperature).detach()
    p = torch.exp(target - segment_logsumexp(target)[k])
    per_row = p * (segment_logsumexp(pred)[k] - pred) * size[k]
    return per_row.reshape(e, b).sum(dim=-1) / b


def _chunked_loss(
    model: PENN, x, y, y_var=None, beta: float = 0.0, decision=None, rank_weight=0.0, tau=1.0, chunk: int = 8192
) -> torch.Tensor:
    """The training objective ``(E,)`` over ``x`` (rows in decision order) in chunks of ``chunk`` rows."""
    total = torch.zeros(model.ensemble_size, dtype=torch.float64)
    for s in range(0, len(x), chunk):
        sl = slice(s, s + chunk)
        mean, logvar = model(x[sl])
        part = gaussian_nll(mean, logvar, y[sl], None if y_var is None else y_var[sl], beta)
        if rank_weight:
            part = part + rank_weight * listwise_loss(mean, y[sl], decision[sl], tau)
        total += part.double() * len(x[sl])
    return total / len(x)


def train_penn(
    features,
    labels,
    *,
    groups=None,
    label_var=None,
    config: TrainConfig | None = None,
    arch: dict | None = None,
    on_epoch: Callable[[dict], None] | None = None,
) -> TrainResult:
    """Train a PENN on ``features (S, D)`` and ``labels (S,)`` (module docstring for the recipe).

    ``label_var`` ``(S,)`` (label units squared, optional): the variance of the samples each label
    is the mean of (outcome labels: the rollouts' spread); the loss is then the NLL's expectation
    over them (:meth:`~lrmpc.learning.penn.PENN.nll`).

    ``arch`` overrides :class:`~lrmpc.learning.penn.PENNConfig` fields (``in_dim`` comes from the
    data). ``on_epoch(info)`` is called after every epoch with ``epoch``, per-member ``train``,
    ``val``, ``lr``, ``active`` lists and ``best`` validation losses.
    """
    cfg = config if config is not None else TrainConfig()
    x = np.asarray(features, np.float32)  # a memory-mapped array stays on disk
    y = np.asarray(labels, np.float32).reshape(-1)
    _check_data(x, y)
    t0 = time.perf_counter()
    tr, va = split_indices(len(x), cfg.val_fraction, cfg.seed, groups)
    model = _scaled_model(x, y, tr, cfg, arch)
    E = model.ensemble_size
    xt, yt, xv, yv, vt, vv = _normalized(model, x, y, tr, va, cfg.stream_rows, label_var)
    dec_t, dec_v, dec_slot, tau = _decisions(model, x, groups, tr, va, cfg)
    gen = torch.Generator().manual_seed(cfg.seed + 1)
    opt = EnsembleAdam(model.parameters(), E, cfg.lr)
    stopping = _EarlyStopping(model, E, cfg)

    for epoch in range(cfg.max_epochs):
        batches = _batches(model, x, tr, xt, cfg, gen, E, dec_slot)
        train_loss = _train_epoch(model, batches, yt, vt, dec_t, tau, cfg, gen, opt, stopping.active, len(tr))
        val_loss = _validation_loss(model, xv, yv, vv, dec_v, tau, cfg)
        was_active = stopping.update(epoch, train_loss, val_loss, opt)
        if on_epoch is not None:
            on_epoch(stopping.info(epoch, train_loss, val_loss, was_active, opt))
        if not stopping.active.any():
            break

    stopping.restore()
    model.eval()
    model.requires_grad_(False)
    summary = {
        "n_train": int(len(tr)),
        "n_val": int(len(va)),
        "split": "group" if groups is not None else "iid",
        "stream_rows": cfg.stream_rows,
        "target_spread": label_var is not None,
        **stopping.summary(opt),
        "wall_s": time.perf_counter() - t0,
        "torch_threads": torch.get_num_threads(),
    }
    return TrainResult(model=model, curve=_final_curve(stopping, cfg), summary=summary)


def _scaled_model(x, y, tr, cfg: TrainConfig, arch: dict | None) -> PENN:
    """A new PENN for inputs ``x`` (``arch``: :class:`~lrmpc.learning.penn.PENNConfig` overrides) with
    its scalers fitted on the training rows ``tr`` only (in blocks of ``cfg.stream_rows`` rows when
    streamed)."""
    model = PENN(PENNConfig(in_dim=x.shape[1], **(arch or {})), seed=cfg.seed)
    if cfg.stream_rows is None:
        model.fit_scalers(x[tr], y[tr])  # training split only
    else:
        y_tr = y[tr].astype(np.float64)
        model.set_scalers(*block_moments(x, tr, cfg.stream_rows), y_tr.mean(), y_tr.std())
    return model


def _decisions(model: PENN, x, groups, tr, va, cfg: TrainConfig):
    """What the ranking term needs (all None and ``tau`` 1 without it, ``rank_weight`` 0): the decision
    ids of the training and validation rows, each training row's decision as ``0..U-1``, and the
    temperature ``tau`` in normalised target units."""
    if not cfg.rank_weight > 0:
        return None, None, None, 1.0
    from lrmpc.learning.dataset import decision_ids

    dec = torch.from_numpy(decision_ids(x, groups))
    dec_t, dec_v = dec[tr], dec[va]
    _, dec_slot = torch.unique(dec_t, return_inverse=True)  # 0..U-1 per training row
    return dec_t, dec_v, dec_slot, cfg.rank_temperature / float(model.target_std)  # label -> normalised units


def _train_epoch(model: PENN, batches, yt, vt, dec_t, tau, cfg: TrainConfig, gen, opt, active, n: int) -> list:
    """One pass over ``batches`` (of :func:`_batches`), updating the ``active`` members; returns each
    member's mean training loss ``(E,)`` over the ``n`` training rows (per-row targets ``yt``, label
    variances ``vt`` and decisions ``dec_t``, normalised)."""
    model.train()
    sums = torch.zeros(model.ensemble_size, dtype=torch.float64)
    for xb, idx in batches:
        if cfg.input_noise > 0:
            xb = xb + cfg.input_noise * torch.randn(xb.shape, generator=gen)
        mean, logvar = model(xb)
        losses = gaussian_nll(mean, logvar, yt[idx], None if vt is None else vt[idx], cfg.beta_nll)
        if dec_t is not None:
            losses = losses + cfg.rank_weight * listwise_loss(mean, yt[idx], dec_t[idx], tau)
        losses = losses + model.bound_penalty()
        opt.zero_grad()
        losses.sum().backward()
        opt.step(active)
        sums += losses.detach().double() * idx.shape[1]
    return (sums / n).tolist()


def _validation_loss(model: PENN, xv, yv, vv, dec_v, tau, cfg: TrainConfig) -> list:
    """Each member's training objective ``(E,)`` on the validation split, in evaluation mode."""
    model.eval()
    with torch.no_grad():
        return _chunked_loss(model, xv, yv, vv, cfg.beta_nll, dec_v, cfg.rank_weight, tau).tolist()


def _final_curve(stopping: _EarlyStopping, cfg: TrainConfig) -> dict:
    """The learning curve with its units and each member's best and stopping epochs."""
    curve = stopping.curve
    curve.update(
        units="Gaussian NLL per sample in normalised target units (0.5 log 2pi dropped)"
        + (f", plus {cfg.rank_weight:g} x the listwise ranking loss" if cfg.rank_weight > 0 else ""),
        best_epoch=stopping.best_epoch,
        stopped_epoch=stopping.stopped,
    )
    return curve


def _check_data(x: np.ndarray, y: np.ndarray) -> None:
    if x.ndim != 2 or len(x) != len(y):
        raise ValueError(f"features (S, D) and labels (S,) required, got {x.shape} and {y.shape}")
    if len(x) < 4:
        raise ValueError(f"need at least 4 samples to train, got {len(x)}")


def _normalized(model: PENN, x, y, tr, va, stream, label_var):
    """The splits in normalised units: training inputs (None when streamed) and targets, validation
    inputs and targets, and the label variances of both (None without ``label_var``)."""
    with torch.no_grad():
        xt = None if stream else model.normalize_inputs(torch.from_numpy(x[tr]))
        yt = model.normalize_targets(torch.from_numpy(y[tr]))
        xv = model.normalize_inputs(torch.from_numpy(x[va]))
        yv = model.normalize_targets(torch.from_numpy(y[va]))
        vt = vv = None
        if label_var is not None:
            lv = torch.from_numpy(np.asarray(label_var, np.float32).reshape(-1)) / model.target_std**2
            vt, vv = lv[tr], lv[va]
    return xt, yt, xv, yv, vt, vv


def _batches(model: PENN, x, tr, xt, cfg: TrainConfig, gen, E: int, dec_slot):
    """One epoch's ``(inputs E x B x D, positions E x B in the training split)``: each member its own
    order (bootstrap draws, whole decisions with the ranking term, ``dec_slot`` per training row);
    streamed (``cfg.stream_rows``): blocks in a random order, read from ``x`` one at a time."""
    n, B, stream = len(tr), cfg.batch_size, cfg.stream_rows
    if stream is not None:
        for lo in (torch.randperm(-(-n // stream), generator=gen) * stream).tolist():
            with torch.no_grad():
                block = model.normalize_inputs(torch.from_numpy(np.asarray(x[tr[lo : lo + stream]])))
            order = torch.stack([torch.randperm(len(block), generator=gen) for _ in range(E)])
            for s in range(0, len(block), B):
                yield block[order[:, s : s + B]], order[:, s : s + B] + lo
        return
    if cfg.bootstrap:
        order = torch.randint(0, n, (E, n), generator=gen)
    elif dec_slot is not None:  # each member its own order of whole decisions, a decision's rows kept together
        n_dec = int(dec_slot.max()) + 1
        order = torch.stack(
            [torch.argsort(torch.randperm(n_dec, generator=gen)[dec_slot], stable=True) for _ in range(E)]
        )
    else:
        order = torch.stack([torch.randperm(n, generator=gen) for _ in range(E)])
    for s in range(0, n, B):
        yield xt[order[:, s : s + B]], order[:, s : s + B]  # E x B x D, E x B


class _EarlyStopping:
    """Each member's own schedule: the best validation loss and its snapshot, the plateau scheduler
    of its learning rate, patience, and the learning curve (None after the member stopped)."""

    def __init__(self, model: PENN, E: int, cfg: TrainConfig):
        self.E, self.cfg = E, cfg
        self.placeholders = [torch.optim.SGD([torch.zeros(1, requires_grad=True)], lr=cfg.lr) for _ in range(E)]
        self.schedulers = [
            torch.optim.lr_scheduler.ReduceLROnPlateau(o, mode="min", factor=cfg.lr_factor, patience=cfg.lr_patience)
            for o in self.placeholders
        ]
        self.params = {n: p for n, p in model.named_parameters()}
        self.best_state = {n: p.detach().clone() for n, p in self.params.items()}
        self.best = [math.inf] * E
        self.best_epoch = [-1] * E
        self.stopped: list[int | None] = [None] * E
        self.bad = [0] * E
        self.active = torch.ones(E, dtype=torch.bool)
        self.curve = {"epoch": [], "train": [[] for _ in range(E)], "val": [[] for _ in range(E)]}
        self.curve["lr"] = [[] for _ in range(E)]

    def update(self, epoch: int, train_loss: list, val_loss: list, opt: EnsembleAdam) -> torch.Tensor:
        """Record an epoch; returns which members were active in it."""
        curve = self.curve
        curve["epoch"].append(epoch)
        was_active = self.active.clone()
        for e in range(self.E):
            if not was_active[e]:
                for key in ("train", "val", "lr"):
                    curve[key][e].append(None)
                continue
            curve["train"][e].append(train_loss[e])
            curve["val"][e].append(val_loss[e])
            curve["lr"][e].append(opt.lr[e])
            if val_loss[e] < self.best[e]:
                self.best[e], self.best_epoch[e], self.bad[e] = val_loss[e], epoch, 0
                with torch.no_grad():
                    for name, p in self.params.items():
                        self.best_state[name][e].copy_(p[e])
            else:
                self.bad[e] += 1
            self.schedulers[e].step(val_loss[e])
            opt.lr[e] = float(self.placeholders[e].param_groups[0]["lr"])
            if self.bad[e] >= self.cfg.patience:
                self.active[e] = False
                self.stopped[e] = epoch
        return was_active

    def info(self, epoch: int, train_loss: list, val_loss: list, was_active, opt: EnsembleAdam) -> dict:
        """What ``train_penn``'s ``on_epoch`` gets after an epoch."""
        return {
            "epoch": epoch,
            "max_epochs": self.cfg.max_epochs,
            "train": [train_loss[e] if was_active[e] else None for e in range(self.E)],
            "val": [val_loss[e] if was_active[e] else None for e in range(self.E)],
            "lr": list(opt.lr),
            "active": self.active.tolist(),
            "best": list(self.best),
        }

    def summary(self, opt: EnsembleAdam) -> dict:
        """The schedule's part of the training summary."""
        return {
            "epochs_run": len(self.curve["epoch"]),
            "best_epoch": self.best_epoch,
            "best_val_nll": self.best,
            "stopped_epoch": self.stopped,
            "final_lr": list(opt.lr),
        }

    def restore(self) -> None:
        """Every member back at its own best snapshot."""
        with torch.no_grad():
            for name, p in self.params.items():
                p.copy_(self.best_state[name])


def train_header(result: TrainResult, config: TrainConfig, data_meta: dict | None = None) -> dict:
    """The checkpoint header entries describing the training run (plain data)."""
    meta = dict(data_meta or {})
    return {
        "training": {"config": dataclasses.asdict(config), "summary": result.summary},
        "data": {
            k: meta.get(k) for k in ("label_kind", "scenarios", "seeds", "counts", "package_version", "view_range_m")
        },
    }


def write_curve(result_or_curve, json_path, png_path=None) -> list[Path]:
    """Write the learning curve as JSON and (when ``png_path``) a PNG figure, both atomically."""
    from lrmpc.io import write_atomic

    curve = result_or_curve.curve if isinstance(result_or_curve, TrainResult) else result_or_curve
    Path(json_path).parent.mkdir(parents=True, exist_ok=True)
    written = [write_atomic(json_path, json.dumps(curve, indent=1) + "\n")]
    if png_path is not None:
        written.append(write_atomic(png_path, lambda f: _plot_curve(curve, f)))
    return written


def _plot_curve(curve: dict, fileobj) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 4), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    epochs = np.asarray(curve["epoch"])
    colors = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown"]
    for e, (tr, va) in enumerate(zip(curve["train"], curve["val"])):
        c = colors[e % len(colors)]
        tr_a = np.array([np.nan if v is None else v for v in tr], float)
        va_a = np.array([np.nan if v is None else v for v in va], float)
        ax.plot(epochs, tr_a, color=c, alpha=0.5, lw=1, label=f"member {e} train")
        ax.plot(epochs, va_a, color=c, lw=2, label=f"member {e} val")
        be = curve.get("best_epoch", [None] * len(curve["val"]))[e]
        if be is not None and 0 <= be < len(va_a):
            ax.plot([epochs[be]], [va_a[be]], "o", color=c)
    ax.set_xlabel("epoch")
    ax.set_ylabel("Gaussian NLL (normalised)")
    ax.set_title("PENN learning curve (dot: each member's early-stopping snapshot)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(fileobj, format="png")
