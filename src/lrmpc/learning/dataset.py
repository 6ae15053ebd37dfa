"""The risk dataset: ``features (S, D)``, ``labels (S,)`` and JSON metadata, in one of two layouts.

- a ``.npz`` file (``numpy.savez_compressed``, nothing pickled): compact, read whole into memory;
- a **directory** (any path that does not end in ``.npz``): one ``NAME.npy`` per array and
  ``meta.json``. Its arrays are memory-mapped when loaded (``Dataset.mapped``), so a dataset larger
  than the memory can be trained on (``lrmpc train-risk`` reads the training rows block by block:
  :attr:`lrmpc.learning.train.TrainConfig.stream_rows`).

The arrays (the same names in both):

- ``features``: ``(S, D)`` float32, columns as the feature schema in the metadata;
- ``labels``: ``(S,)`` float32, the risk label of each sample;
- ``groups`` (optional): ``(S,)`` int64, an id shared by correlated samples (e.g. the episode);
  training splits train/validation by group when it is present, so that one episode never feeds
  both sides;
- extra per-sample arrays (optional, ``save_dataset(extra=...)``, read back in ``Dataset.extra``):
  numeric ``(S, ...)`` arrays such as ``collision`` (bool) and ``raw_labels`` written by
  ``lrmpc collect``; training ignores them;
- ``meta``: a 0-d unicode array holding one JSON object::

      {"format": "lrmpc-risk-dataset", "format_version": 1,
       "feature_schema": {...}, "label_kind": "heuristic" | "rollout" | "hindsight" | "outcome",
       "scenarios": [...], "seeds": [...], "package_version": "0.1.0",
       "counts": {"samples": S, "features": D, "groups": G}, ...any extra keys}

Saving is atomic (a temporary file, or directory, next to the target, fsync, ``os.replace``): a
reader never sees half a dataset. Loading uses ``np.load(allow_pickle=False)`` and turns every
problem (not a zip, truncated, missing array, wrong shape or dtype, non-finite values, different
feature schema) into one :class:`DatasetError` naming the file and the problem.
"""

from __future__ import annotations

import json
import os
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lrmpc.io import write_atomic
from lrmpc.learning.features import FEATURE_SCHEMA, compatible_schema_mismatch, schema_mismatch

DATASET_FORMAT = "lrmpc-risk-dataset"
DATASET_FORMAT_VERSION = 1
LABEL_KINDS = ("heuristic", "rollout", "hindsight", "outcome")
#: the metadata file of a dataset directory
META_FILE = "meta.json"
#: rows read at a time from a dataset directory: checked for finite values, and trained on
#: (``lrmpc train-risk``'s default; 25 MB of features at D = 94, a few times that while a block is read)
STREAM_ROWS = 1 << 16


class DatasetError(ValueError):
    """A dataset file that cannot be used; the message names the file and the problem."""


@dataclass
class Dataset:
    """A loaded dataset: ``features (S, D)`` float32, ``labels (S,)`` float32, ``groups (S,)`` or None;
    ``mapped``: the arrays are memory-mapped from a dataset directory (not in memory)."""

    features: np.ndarray
    labels: np.ndarray
    meta: dict
    groups: np.ndarray | None = None
    extra: dict = field(default_factory=dict)
    mapped: bool = False

    def __len__(self) -> int:
        return len(self.labels)


def _check_arrays(features, labels, groups, schema) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    f = np.asarray(features, dtype=np.float32)
    y = np.asarray(labels, dtype=np.float32)
    if f.ndim != 2:
        raise DatasetError(f"features must be 2-D (S, D), got shape {f.shape}")
    if y.ndim != 1 or len(y) != len(f):
        raise DatasetError(f"labels must have shape ({len(f)},), got {y.shape}")
    if f.shape[1] != schema["dim"]:
        raise DatasetError(f"features have {f.shape[1]} columns but the feature schema has {schema['dim']}")
    if not all(np.isfinite(f[s : s + STREAM_ROWS]).all() for s in range(0, len(f), STREAM_ROWS)):
        raise DatasetError("features contain NaN or inf")
    if not np.all(np.isfinite(y)):
        raise DatasetError("labels contain NaN or inf")
    g = None
    if groups is not None:
        g = np.asarray(groups)
        if g.shape != y.shape or not np.issubdtype(g.dtype, np.integer):
            raise DatasetError(f"groups must be integers of shape {y.shape}, got {g.dtype} {g.shape}")
        g = g.astype(np.int64)
    return f, y, g


_RESERVED = ("features", "labels", "meta", "groups")


def save_dataset(
    path, features, labels, meta: dict | None = None, *, groups=None, schema: dict | None = None, extra=None
) -> Path:
    """Write a dataset atomically; returns the path. ``meta`` needs ``label_kind``; ``feature_schema``,
    ``package_version``, ``format`` and ``counts`` are filled in (``schema`` defaults to
    :data:`~lrmpc.learning.features.FEATURE_SCHEMA`). ``extra``: more per-sample numeric arrays
    ``{name: (S, ...)}`` (e.g. ``collision``), stored under their names."""
    schema = dict(schema if schema is not None else (meta or {}).get("feature_schema", FEATURE_SCHEMA))
    f, y, g = _check_arrays(features, labels, groups, schema)
    meta = _completed_meta(meta, schema, len(y), int(len(np.unique(g))) if g is not None else None)
    try:
        text = json.dumps(meta)
    except TypeError as exc:
        raise DatasetError(f"metadata is not JSON-serialisable: {exc}") from exc
    arrays = {"features": f, "labels": y, "meta": np.array(text)}
    if g is not None:
        arrays["groups"] = g
    for name, value in (extra or {}).items():
        a = np.asarray(value)
        if name in _RESERVED or not name.isidentifier():
            raise DatasetError(f"extra array name {name!r} is reserved or not an identifier")
        if a.dtype.kind not in "biuf" or a.shape[:1] != y.shape:
            raise DatasetError(f"extra array {name!r} must be numeric with {len(y)} rows, got {a.dtype} {a.shape}")
        arrays[name] = a
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    if Path(path).suffix != ".npz":
        return _write_directory_by_blocks(Path(path), {k: [a] for k, a in arrays.items() if k != "meta"}, meta)
    return write_atomic(path, lambda fh: np.savez_compressed(fh, **arrays))


def _completed_meta(meta: dict | None, schema: dict, samples: int, groups: int | None) -> dict:
    """``meta`` with the format, feature schema, package version and counts filled in."""
    from lrmpc import __version__

    meta = dict(meta or {})
    kind = meta.get("label_kind")
    if kind not in LABEL_KINDS:
        raise DatasetError(f"meta['label_kind'] must be one of {LABEL_KINDS}, got {kind!r}")
    meta.update(
        format=DATASET_FORMAT,
        format_version=DATASET_FORMAT_VERSION,
        feature_schema=schema,
        package_version=meta.get("package_version", __version__),
        counts={"samples": int(samples), "features": int(schema["dim"]), "groups": groups},
    )
    meta.setdefault("scenarios", [])
    meta.setdefault("seeds", [])
    return meta


def save_dataset_by_blocks(path, columns: dict, meta: dict, *, schema: dict | None = None) -> Dataset:
    """Write the dataset directory ``path`` whose array ``NAME`` is the concatenation of the parts
    ``columns[NAME]`` (``features``, ``labels``, ``groups`` and any extra arrays), :data:`STREAM_ROWS`
    rows at a time, so that the whole never has to be in memory: a part is an array or anything with
    ``len``, ``shape``, ``dtype`` and row slicing (e.g. one collection shard read on demand). ``meta``
    as :func:`save_dataset`'s. Returns the dataset loaded (memory-mapped), which checks every array."""
    schema = dict(schema if schema is not None else meta.get("feature_schema", FEATURE_SCHEMA))
    groups = columns.get("groups")
    n_groups = len(np.unique(np.concatenate([np.asarray(g) for g in groups]))) if groups else None
    meta = _completed_meta(meta, schema, sum(len(p) for p in columns["labels"]), n_groups)
    return load_dataset(_write_directory_by_blocks(Path(path), columns, meta), expect_schema=None)


def _write_directory_by_blocks(path: Path, columns: dict[str, list[np.ndarray]], meta: dict) -> Path:
    """The directory layout: ``NAME.npy`` per array, the concatenation of ``columns[NAME]`` copied
    :data:`STREAM_ROWS` rows at a time into a memory-mapped ``.npy``, and ``meta.json``; written
    into a temporary directory and moved onto ``path`` (:func:`lrmpc.io.atomic_directory`: an
    earlier dataset directory there is replaced)."""
    from lrmpc.io import atomic_directory

    if path.exists() and not (path.is_dir() and (path / META_FILE).is_file()):
        raise DatasetError(f"{path}: exists and is not a dataset directory; give another path")
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_directory(path) as tmp:
        for name, parts in columns.items():
            shape = (sum(len(p) for p in parts), *parts[0].shape[1:])
            target = np.lib.format.open_memmap(tmp / f"{name}.npy", mode="w+", dtype=parts[0].dtype, shape=shape)
            row = 0
            for part in parts:
                for s in range(0, len(part), STREAM_ROWS):
                    chunk = np.asarray(part[s : s + STREAM_ROWS])
                    target[row : row + len(chunk)] = chunk
                    row += len(chunk)
            target.flush()
            del target
            with open(tmp / f"{name}.npy", "rb") as fh:
                os.fsync(fh.fileno())
        write_atomic(tmp / META_FILE, json.dumps(meta))
    return path


class DatasetWriter:
    """Accumulates chunks of samples, then writes one dataset with :func:`save_dataset`.

    >>> w = DatasetWriter(label_kind="heuristic", scenarios=["circle-crossing"])
    >>> w.add(features, labels, group=episode_id)     # doctest: +SKIP
    >>> w.save("data/risk.npz", seeds=[1000, 1001])   # doctest: +SKIP
    """

    def __init__(self, *, label_kind: str, schema: dict | None = None, **meta):
        if label_kind not in LABEL_KINDS:
            raise DatasetError(f"label_kind must be one of {LABEL_KINDS}, got {label_kind!r}")
        self.schema = dict(schema if schema is not None else FEATURE_SCHEMA)
        self.meta = {"label_kind": label_kind, **meta}
        self._f: list[np.ndarray] = []
        self._y: list[np.ndarray] = []
        self._g: list[np.ndarray] = []
        self._any_group = False

    def __len__(self) -> int:
        return sum(len(y) for y in self._y)

    def add(self, features, labels, *, group: int | None = None) -> None:
        """Append ``features (M, D)`` and ``labels (M,)``; ``group`` tags them (e.g. the episode)."""
        f, y, _ = _check_arrays(features, labels, None, self.schema)
        self._f.append(f)
        self._y.append(y)
        self._g.append(np.full(len(y), -1 if group is None else int(group), dtype=np.int64))
        self._any_group |= group is not None

    def save(self, path, **meta) -> Path:
        d = self.schema["dim"]
        f = np.concatenate(self._f) if self._f else np.zeros((0, d), np.float32)
        y = np.concatenate(self._y) if self._y else np.zeros(0, np.float32)
        g = np.concatenate(self._g) if self._any_group else None
        return save_dataset(path, f, y, {**self.meta, **meta}, groups=g, schema=self.schema)


def load_dataset(path, expect_schema: dict | None = FEATURE_SCHEMA) -> Dataset:
    """Read and validate a dataset; ``expect_schema=None`` accepts any feature schema.

    Raises :class:`DatasetError` (a ``ValueError``) with one clear message for every problem.
    """
    path = Path(path)

    def fail(why: str):
        raise DatasetError(f"{path}: {why}")

    mapped = path.is_dir()
    if mapped:
        arrays = _read_directory(path, fail)
    elif not path.is_file():
        fail("no such file")
    else:
        arrays = _read_archive(path, fail)
    names = set(arrays)
    missing = [k for k in ("features", "labels", "meta") if k not in names]
    if missing:
        fail(f"missing array(s) {', '.join(missing)} (has {', '.join(sorted(names)) or 'none'})")
    features, labels, meta_arr = arrays["features"], arrays["labels"], arrays["meta"]
    groups = arrays.get("groups")
    extra = {k: arrays[k] for k in sorted(names - set(_RESERVED))}
    if meta_arr.shape != () or meta_arr.dtype.kind != "U":
        fail("'meta' is not a JSON string")
    try:
        meta = json.loads(str(meta_arr))
    except json.JSONDecodeError as exc:
        fail(f"'meta' is not valid JSON ({exc})")
    if not isinstance(meta, dict) or meta.get("format") != DATASET_FORMAT:
        fail(f"not an lrmpc risk dataset (format {meta.get('format') if isinstance(meta, dict) else None!r})")
    if meta.get("format_version") != DATASET_FORMAT_VERSION:
        fail(f"dataset format version {meta.get('format_version')!r}, this lrmpc reads {DATASET_FORMAT_VERSION}")
    schema = meta.get("feature_schema")
    if not isinstance(schema, dict) or not isinstance(schema.get("dim"), int):
        fail("metadata has no valid feature_schema")
    if expect_schema is not None:
        why = compatible_schema_mismatch(schema, expect_schema)
        if why is not None:
            fail(f"{why} (the dataset was written with another feature schema; re-collect it)")
    if features.dtype != np.float32 or labels.dtype != np.float32:
        fail(f"features/labels must be float32, got {features.dtype}/{labels.dtype}")
    try:
        features, labels, groups = _check_arrays(features, labels, groups, schema)
    except DatasetError as exc:
        fail(str(exc))
    if meta.get("label_kind") not in LABEL_KINDS:
        fail(f"label_kind {meta.get('label_kind')!r} is not one of {LABEL_KINDS}")
    bad = [k for k, a in extra.items() if a.dtype.kind not in "biuf" or a.shape[:1] != labels.shape]
    if bad:
        fail(f"extra array {bad[0]!r} is not numeric with one row per sample")
    return Dataset(features=features, labels=labels, meta=meta, groups=groups, extra=extra, mapped=mapped)


def _read_archive(path: Path, fail) -> dict:
    """Every array of the ``.npz`` at ``path``, read into memory (``fail(why)`` raises)."""
    with open(path, "rb") as fh:
        if fh.read(4) != b"PK\x03\x04":
            fail("corrupt or truncated dataset file (not an .npz zip archive)")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except ValueError as exc:
        if "allow_pickle" in str(exc):
            fail("refused: the file holds pickled object arrays (a dataset holds only numeric arrays and JSON)")
        fail(f"corrupt or truncated dataset file ({type(exc).__name__}: {exc})")
    except (zipfile.BadZipFile, EOFError, OSError, KeyError, zlib.error) as exc:
        fail(f"corrupt or truncated dataset file ({type(exc).__name__}: {exc})")


def _read_directory(path: Path, fail) -> dict:
    """Every array of the dataset directory at ``path``, memory-mapped, and its ``meta`` (``fail(why)``
    raises)."""
    if not (path / META_FILE).is_file():
        fail(f"a directory without {META_FILE}: not a dataset directory")
    try:
        arrays = {"meta": np.array((path / META_FILE).read_text(encoding="utf-8"))}
    except (OSError, UnicodeDecodeError) as exc:
        fail(f"unreadable {META_FILE} ({type(exc).__name__}: {exc})")
    for npy in sorted(path.glob("*.npy")):
        try:
            arrays[npy.stem] = np.load(npy, mmap_mode="r", allow_pickle=False)
        except (ValueError, OSError, EOFError) as exc:
            fail(f"corrupt or truncated array {npy.name} ({type(exc).__name__}: {exc})")
    return arrays


def merge_datasets(datasets: list[Dataset], names: list[str] | None = None, out=None) -> Dataset:
    """One dataset of several (e.g. HR-MPC-driven data plus data the learned planner drove: DAgger).

    They must share the feature schema, the label kind and the collision label; groups are
    renumbered so that a group of one never merges with a group of another (each source's episodes
    stay apart in the train/validation split); a source without groups gives one group per sample.
    Extra arrays present in every source are kept. ``meta`` is the first source's, with ``seeds``
    and ``scenarios`` the unions and ``sources`` (name, samples, seeds, generator) of each. A single dataset is
    returned as it is. ``out`` (a directory path): the merged dataset is written there instead, the
    sources copied :data:`STREAM_ROWS` rows at a time (only the groups are held in memory), and
    returned memory-mapped. Raises :class:`DatasetError` naming the source that does not fit.
    """
    if not datasets:
        raise DatasetError("no datasets to merge")
    if len(datasets) == 1:
        return datasets[0]
    names = names or [f"dataset {i}" for i in range(len(datasets))]
    _check_mergeable(datasets, names)
    groups, n_groups = _renumbered_groups(datasets)
    keys = set.intersection(*(set(d.extra) for d in datasets))
    meta = _merged_meta(datasets, names, n_groups)
    if out is not None:
        columns = {
            "features": [d.features for d in datasets],
            "labels": [d.labels for d in datasets],
            "groups": groups,
            **{k: [d.extra[k] for d in datasets] for k in sorted(keys)},
        }
        return save_dataset_by_blocks(out, columns, meta)
    return Dataset(
        features=np.concatenate([d.features for d in datasets]),
        labels=np.concatenate([d.labels for d in datasets]),
        meta=meta,
        groups=np.concatenate(groups),
        extra={k: np.concatenate([d.extra[k] for d in datasets]) for k in sorted(keys)},
    )


def _check_mergeable(datasets: list[Dataset], names: list[str]) -> None:
    """Raise :class:`DatasetError` naming the first source whose feature schema, label kind or
    collision label differs from the first source's."""
    first = datasets[0]

    def cap(d):
        return (d.meta.get("collect_config") or {}).get("collision_label")

    for name, d in zip(names[1:], datasets[1:]):
        why = schema_mismatch(d.meta["feature_schema"], first.meta["feature_schema"])
        if why is not None:
            raise DatasetError(f"{name}: {why} (not the feature schema of {names[0]})")
        if d.meta.get("label_kind") != first.meta.get("label_kind"):
            raise DatasetError(
                f"{name}: label kind {d.meta.get('label_kind')!r}, {names[0]} has {first.meta.get('label_kind')!r}"
            )
        if cap(d) != cap(first):
            raise DatasetError(f"{name}: collision label {cap(d)}, {names[0]} has {cap(first)}")


def _renumbered_groups(datasets: list[Dataset]) -> tuple[list[np.ndarray], int]:
    """Each source's groups as ``0..`` numbers after those of the sources before it (one group per
    sample for a source without groups), and the number of groups in all."""
    groups, offset = [], 0
    for d in datasets:
        g = d.groups if d.groups is not None else np.arange(len(d))
        _, inverse = np.unique(g, return_inverse=True)
        groups.append(inverse.astype(np.int64) + offset)
        offset += int(inverse.max()) + 1 if len(inverse) else 0
    return groups, offset


def _merged_meta(datasets: list[Dataset], names: list[str], n_groups: int) -> dict:
    """The first source's metadata with the union of the seeds and scenarios, the largest view range,
    each source's name, samples, seeds and generator, and the merged counts."""
    first = datasets[0]
    meta = dict(first.meta)
    meta["seeds"] = sorted({s for d in datasets for s in d.meta.get("seeds", [])})
    meta["scenarios"] = list(dict.fromkeys(s for d in datasets for s in d.meta.get("scenarios", [])))
    ranges = [d.meta["view_range_m"] for d in datasets if d.meta.get("view_range_m") is not None]
    meta["view_range_m"] = max(ranges) if ranges else None
    meta["sources"] = [
        {"name": n, "samples": len(d), "seeds": d.meta.get("seeds"), "generator": d.meta.get("generator")}
        for n, d in zip(names, datasets)
    ]
    meta["counts"] = {"samples": sum(len(d) for d in datasets), "features": first.features.shape[1], "groups": n_groups}
    return meta


__all__ = [
    "DATASET_FORMAT",
    "DATASET_FORMAT_VERSION",
    "LABEL_KINDS",
    "Dataset",
    "DatasetError",
    "DatasetWriter",
    "STREAM_ROWS",
    "load_dataset",
    "merge_datasets",
    "save_dataset",
    "save_dataset_by_blocks",
]


#: leading feature columns every candidate of one decision shares (robot velocity, guide and goal terms)
DECISION_COLUMNS = 6


def decision_ids(features, groups=None) -> np.ndarray:
    """``(S,)`` int64: the decision each row belongs to, numbered 0.. in row order.

    A decision is a run of consecutive rows of one group (episode) with equal first
    :data:`DECISION_COLUMNS` features, which all candidates of a decision share (``lrmpc collect``
    writes a decision's candidates together). Two decisions in a row with identical robot and goal
    columns (a robot standing still) become one."""
    x = np.asarray(features)
    head = x[:, :DECISION_COLUMNS]
    new = np.ones(len(x), bool)
    new[1:] = np.any(head[1:] != head[:-1], axis=1)
    if groups is not None:
        g = np.asarray(groups)
        new[1:] |= g[1:] != g[:-1]
    return np.cumsum(new) - 1
