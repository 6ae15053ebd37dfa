"""Episode records on disk: the one reader and the one appender of ``episodes.jsonl``.

A run directory's ``episodes.jsonl`` holds one JSON object per line, each the record of one episode
(:func:`lrmpc.eval.metrics.episode_record`, or an error record with ``"outcome": "error"``) keyed by
:data:`~lrmpc.eval.metrics.RECORD_KEY` ``(method, scenario, episode)``. Every command that reads
records (``benchmark --resume``, ``report``, ``compare``, ``reproduce``) reads them through
:func:`read_records`, so they agree on the same file:

* Only a final line without its newline may be damaged (a run killed while appending): such a
  line that is not a complete record is dropped and reported as truncated; a complete record
  without its final newline is kept (and also reported, so that a resumed run rewrites the line).
  Any other invalid line, a complete last line included (every append ends with its newline, so
  that is no interrupted append), is a :class:`RecordFileError` naming the line.
* A key that occurs more than once is kept once: its first record that is not an error, or its
  first record if all are errors.
* ``episodes.jsonl.gz`` (as exported by ``lrmpc reproduce``) is read the same way.
"""

from __future__ import annotations

import gzip
import json
import os
from pathlib import Path

from lrmpc.eval.aggregate import ERROR_OUTCOME
from lrmpc.eval.metrics import RECORD_KEY

EPISODES_FILE = "episodes.jsonl"
CONFIG_FILE = "config.json"

Key = tuple[str, str, int]


class RecordFileError(ValueError):
    """An ``episodes.jsonl`` with a damaged line before its last one."""


def record_key(record: dict) -> Key:
    """``(method, scenario, episode)`` of a record."""
    return (str(record["method"]), str(record["scenario"]), int(record["episode"]))


def read_records(path: str | os.PathLike, notes: list[str] | None = None) -> tuple[list[dict], bool]:
    """The records of ``path`` (module docstring for the rules) and whether its last line was
    truncated. A missing file has no records. ``notes``, if given, receives one line per repair
    (a dropped last line, ignored duplicates) for reports to show."""
    path = Path(path)
    if not path.exists():
        return [], False
    data = path.read_bytes()
    if path.suffix == ".gz":
        data = gzip.decompress(data)
    complete_end = data.endswith(b"\n")
    lines = data.split(b"\n")
    if complete_end:
        lines = lines[:-1]
    records: list[dict] = []
    truncated = False
    for n, raw in enumerate(lines, start=1):
        last = n == len(lines)
        if not raw.strip():
            truncated = truncated or (last and not complete_end)
            continue
        try:
            record = json.loads(raw)
            if not isinstance(record, dict) or any(k not in record for k in RECORD_KEY):
                raise ValueError(f"not an episode record (needs {', '.join(RECORD_KEY)})")
            record_key(record)
        except (ValueError, TypeError) as exc:
            if last and not complete_end:
                truncated = True
                if notes is not None:
                    notes.append(f"{path}: skipped truncated last line {n}")
                break
            what = f"invalid JSON ({exc.msg})" if isinstance(exc, json.JSONDecodeError) else str(exc)
            raise RecordFileError(
                f"{path}:{n}: {what}: line {n} is not a valid episode record; fix or remove it"
            ) from exc
        truncated = truncated or (last and not complete_end)
        records.append(record)
    return _one_per_key(records, path, notes), truncated


def _one_per_key(records: list[dict], path: Path, notes: list[str] | None) -> list[dict]:
    kept: dict[Key, dict] = {}
    duplicates = 0
    for record in records:
        key = record_key(record)
        if key not in kept:
            kept[key] = record
            continue
        duplicates += 1
        if kept[key].get("outcome") == ERROR_OUTCOME and record.get("outcome") != ERROR_OUTCOME:
            kept[key] = record  # keeps its place in the file's order
    if duplicates and notes is not None:
        notes.append(f"{path}: {duplicates} duplicate record(s) of the same (method, scenario, episode) ignored")
    return list(kept.values())


def _json_default(obj):
    import numpy as np

    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def dump_json(obj, **kwargs) -> str:
    """``json.dumps`` that also takes numpy scalars and arrays and paths (as records and configs hold)."""
    return json.dumps(obj, default=_json_default, **kwargs)


def record_line(record: dict) -> str:
    """One line of ``episodes.jsonl`` (with its newline)."""
    return dump_json(record) + "\n"


class EpisodeWriter:
    """Appends records to ``episodes.jsonl``, one line each, flushed and fsynced at once (an append
    is the unit of progress of a run: a file rewritten as a whole goes through :mod:`lrmpc.io`)."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self._f = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 (closed in close())

    def append(self, record: dict) -> None:
        try:
            self._f.write(record_line(record))
            self._f.flush()
            os.fsync(self._f.fileno())
        except OSError as exc:  # disk full: name the file (a cut-off line is dropped on --resume)
            from lrmpc.io import named_os_error

            raise named_os_error(exc, self.path) from exc

    def close(self) -> None:
        try:
            self._f.close()
        except OSError as exc:  # the rest of a line that did not fit
            from lrmpc.io import named_os_error

            raise named_os_error(exc, self.path) from exc

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def comparable(records) -> list[str]:
    """``records`` without their wall-time fields (:data:`lrmpc.eval.metrics.TIMING_FIELDS`), as sorted
    canonical JSON lines: two runs of the same episodes give equal lists (NaN-safe)."""
    from lrmpc.eval.metrics import TIMING_FIELDS

    rows = [{k: v for k, v in r.items() if k not in TIMING_FIELDS} for r in records]
    return sorted(dump_json(r, sort_keys=True) for r in rows)


def portable_name(path: str) -> str:
    """How ``config.json`` names the file at absolute ``path``, the same on every machine.

    A packaged resource is ``lrmpc/<path inside the package>`` (e.g. ``lrmpc/models/penn.pt``), a file
    inside a git repository is its path relative to that repository's root, anything else is its
    file name; an existing file gets ``@sha256:<hex digest of its bytes>`` appended, so that a file
    outside the repository (a trained checkpoint, a recording) is still identified by its content.
    """
    import hashlib

    import lrmpc

    p = Path(path).resolve()
    package = Path(lrmpc.__file__).resolve().parent
    if p.is_relative_to(package):
        name = f"lrmpc/{p.relative_to(package).as_posix()}"
    else:
        repo = next((d for d in p.parents if (d / ".git").exists()), None)
        name = p.relative_to(repo).as_posix() if repo is not None else p.name
    if p.is_file():
        name += f"@sha256:{hashlib.sha256(p.read_bytes()).hexdigest()}"
    return name


def portable_paths(value):
    """``value`` (JSON-like) with every absolute path string replaced by its :func:`portable_name`."""
    if isinstance(value, dict):
        return {k: portable_paths(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [portable_paths(v) for v in value]
    if isinstance(value, str) and os.path.isabs(value) and "\n" not in value:
        return portable_name(value)
    return value
