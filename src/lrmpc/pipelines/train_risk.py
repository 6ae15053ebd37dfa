"""Train the PENN risk ensemble on a collected dataset and write its checkpoint (Sec. IV-A).

The one implementation behind ``lrmpc train-risk`` and the ``train`` stage of ``lrmpc reproduce``.
Writes the checkpoint (weights, scalers and a JSON header with the feature schema, architecture,
training config, summary and the uncertainty filters' thresholds ``"thresholds"``: E_delta, eps,
mu_bar, given or chosen on the validation split by
:func:`lrmpc.learning.thresholds.default_thresholds`) and the learning curve as
``<stem>.curve.json`` and ``<stem>.curve.png`` next to it, all atomically.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path


def output_paths(out: Path) -> dict[str, Path]:
    """The files written for checkpoint ``out``: ``checkpoint``, ``curve_json``, ``curve_png``."""
    out = Path(out)
    stem = out.with_suffix("") if out.suffix else out
    return {
        "checkpoint": out,
        "curve_json": stem.with_name(stem.name + ".curve.json"),
        "curve_png": stem.with_name(stem.name + ".curve.png"),
    }


@dataclass
class TrainedRisk:
    """``result``: :class:`lrmpc.learning.train.TrainResult`; ``header``: the checkpoint's header;
    ``paths``: :func:`output_paths` of the checkpoint."""

    result: object
    header: dict
    paths: dict[str, Path]


def train_risk(
    data,
    out: Path,
    *,
    config,
    hidden: int | None = None,
    ensemble_size: int | None = None,
    threads: int = 1,
    cvar_eps: float | None = None,
    jrd_threshold: float | None = None,
    cvar_threshold: float | None = None,
    data_path: str | list[str] | None = None,
    spread: bool = True,
    on_epoch: Callable[[dict], None] | None = None,
) -> TrainedRisk:
    """Train on ``data`` (a :class:`lrmpc.learning.dataset.Dataset`) with ``config``
    (:class:`lrmpc.learning.train.TrainConfig`) and layers ``hidden`` wide and
    ``ensemble_size`` members (None: the :class:`~lrmpc.learning.penn.PENNConfig` defaults), on ``threads`` torch threads; write the
    checkpoint ``out`` and its curves. ``cvar_eps`` (None:
    :data:`~lrmpc.learning.thresholds.DEFAULT_CVAR_EPS`), ``jrd_threshold`` and ``cvar_threshold``
    (None: chosen on the validation split) go into the header's thresholds; ``data_path`` is
    recorded as where the data came from. ``spread``: when the data has ``label_std`` (outcome
    labels), train on the NLL's expectation over the rollouts (their variance is a target too).
    ``on_epoch`` gets each epoch's info (validation NLL per member, members still training)."""
    import numpy as np
    import torch

    from lrmpc.learning.penn import save_checkpoint
    from lrmpc.learning.train import train_header, train_penn, write_curve

    torch.set_num_threads(threads)
    std = data.extra.get("label_std") if spread else None
    result = train_penn(
        data.features,
        data.labels,
        groups=data.groups,
        label_var=None if std is None else np.square(std.astype(np.float64)),
        config=config,
        arch={k: v for k, v in (("hidden", hidden), ("ensemble_size", ensemble_size)) if v is not None},
        on_epoch=on_epoch,
    )
    header = train_header(result, config, data.meta)
    if data_path is not None:
        header["data"]["path"] = data_path
    if "sources" in data.meta:
        header["data"]["sources"] = data.meta["sources"]
    header["thresholds"] = _thresholds(result.model, data, config, cvar_eps, jrd_threshold, cvar_threshold)
    paths = output_paths(out)
    save_checkpoint(paths["checkpoint"], result.model, header, schema=data.meta["feature_schema"])
    write_curve(result, paths["curve_json"], paths["curve_png"])
    return TrainedRisk(result=result, header=header, paths=paths)


def _thresholds(model, data, config, cvar_eps, jrd_threshold, cvar_threshold) -> dict:
    """The uncertainty filters' thresholds of the checkpoint header: chosen on the validation split
    of ``data`` by :func:`lrmpc.learning.thresholds.default_thresholds` (``cvar_eps`` None: its default),
    except ``jrd_threshold`` and ``cvar_threshold`` when given."""
    import numpy as np

    from lrmpc.learning.thresholds import DEFAULT_CVAR_EPS, default_thresholds
    from lrmpc.learning.train import split_indices

    cap = (data.meta.get("collect_config") or {}).get("collision_label")
    collision = data.extra.get("collision")
    if collision is None:
        collision = data.labels >= cap if cap is not None else np.zeros(len(data), bool)
    _, va = split_indices(len(data), config.val_fraction, config.seed, data.groups)
    th = default_thresholds(
        model.numpy_predictor(),
        data.features[va],
        data.labels[va],
        np.asarray(collision, bool)[va],
        collision_label=cap,
        cvar_eps=DEFAULT_CVAR_EPS if cvar_eps is None else cvar_eps,
    )
    if jrd_threshold is not None:
        th["jrd"], th["rule"] = float(jrd_threshold), th["rule"] + "; jrd given by --jrd-threshold"
    if cvar_threshold is not None:
        th["cvar"], th["rule"] = float(cvar_threshold), th["rule"] + "; cvar given by --cvar-threshold"
    return th
