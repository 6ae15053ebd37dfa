"""The episode shards of ``lrmpc collect`` and the dataset written from them.

Partial results are safe: each finished episode is written (atomically) as one shard
``<out-dir>/.<out-name>.parts-<config hash>/<scenario>-<episode>.npz``; a rerun of the same command
reuses the shards it finds, and the final dataset is written atomically at the end, after which
the shards are removed. An ``.npz`` output is assembled in memory; a directory output (any other
path: a memory-mapped dataset, :mod:`lrmpc.learning.dataset`) keeps only a summary of each episode
in memory and is written from the shards, one at a time, so it may be larger than the memory.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np


def shard_dir(out: Path, identity: dict) -> Path:
    digest = hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()[:12]
    return out.parent / f".{out.name}.parts-{digest}"


#: per-sample arrays of an episode's result; the optional ones only with some label kinds
SAMPLE_KEYS = ("features", "labels", "raw_labels", "collision")
OPTIONAL_KEYS = ("label_std", "collision_prob")


def save_shard(path: Path, result: dict) -> None:
    from lrmpc.io import atomic_path

    with atomic_path(path) as tmp:
        np.savez(
            tmp,
            **{k: np.asarray(result[k]) for k in SAMPLE_KEYS + OPTIONAL_KEYS if k in result},
            group=np.int64(result["group"]),
            stats=np.array(json.dumps({k: result[k] for k in ("steps", "outcome", "wall_s")})),
        )


def load_shard(path: Path) -> dict | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            out = {k: z[k] for k in SAMPLE_KEYS + OPTIONAL_KEYS if k in z.files}
            out["group"] = int(z["group"])
            out.update(json.loads(str(z["stats"])))
        return out
    except Exception:  # a damaged shard is simply collected again
        return None


def stored(name: str, column: np.ndarray) -> np.ndarray:
    """A collected column as the dataset stores it: ``raw_labels`` with its NaNs (colliding samples)
    as -1 (both outputs, the ``.npz`` and the directory, go through here)."""
    return np.nan_to_num(column, nan=-1.0) if name == "raw_labels" else column


def summary(result: dict) -> dict:
    """What a directory collection keeps of an episode in memory (its rows stay in the shard)."""
    return {"n": len(result["labels"]), "group": result["group"], "outcome": result["outcome"]}


class ShardRows:
    """One shard's rows as a part of :func:`lrmpc.learning.dataset.save_dataset_by_blocks`: the arrays
    are read from the shard when asked for (``column(name)``), one at a time."""

    def __init__(self, path: Path):
        self.path = path
        with np.load(path, allow_pickle=False) as z:
            self.keys = set(z.files)

    def column(self, name: str, rows: np.ndarray | None = None) -> np.ndarray:
        with np.load(self.path, allow_pickle=False) as z:
            a = z[name]
        return a if rows is None else a[rows]


class _LazyColumn:
    """Rows ``rows`` (None: all) of one shard's array ``name``, read from the shard at every slice
    (not kept: the writer holds one shard's column at a time)."""

    def __init__(self, shard: ShardRows, name: str, rows, n: int, dtype, tail: tuple):
        self.shard, self.name, self.rows, self.n, self.dtype, self.tail = shard, name, rows, n, dtype, tail

    def __len__(self) -> int:
        return self.n

    @property
    def shape(self) -> tuple:
        return (self.n, *self.tail)

    def __getitem__(self, sl):
        data = self.shard.column(self.name, self.rows)
        return stored(self.name, data)[sl]


def save_from_shards(out: Path, parts: list[ShardRows], sizes, pick, groups, meta: dict, schema: dict) -> Path:
    """Write the dataset directory ``out`` from the episodes' shards (``sizes`` rows each), a shard at
    a time; ``pick``: the kept rows of their concatenation (None: all)."""
    from lrmpc.learning.dataset import save_dataset_by_blocks

    starts = np.concatenate([[0], np.cumsum(sizes)])
    rows = [None if pick is None else pick[(pick >= a) & (pick < b)] - a for a, b in zip(starts[:-1], starts[1:])]
    names = ["features", "labels", "collision", "raw_labels"]
    names += [k for k in OPTIONAL_KEYS if all(k in p.keys for p in parts)]
    columns = {}
    for name in names:
        probe = parts[0].column(name)
        columns[name] = [
            _LazyColumn(p, name, r, n if r is None else len(r), probe.dtype, probe.shape[1:])
            for p, r, n in zip(parts, rows, sizes)
        ]
    columns["groups"] = [groups]
    save_dataset_by_blocks(out, columns, meta, schema=schema)
    return out
