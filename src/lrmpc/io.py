"""Atomic file output: a file is either absent, its old version, or completely written.

Every writer of the project (benchmark records and config, reports, figures, animations,
datasets, checkpoints) goes through here, so a run killed at any moment never leaves a
half-written file behind.
"""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Iterator
from pathlib import Path


def _fsync_dir(directory: Path) -> None:
    """Make a rename in ``directory`` durable (best effort: not every filesystem allows it)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path next to ``path`` (same suffix, so writers that dispatch on the suffix
    work); when the block succeeds, fsync it and move it onto ``path``. On an exception the
    temporary file is removed and ``path`` is left as it was."""
    path = Path(path)
    # a fresh unique name (not mkstemp, whose 0600 mode would survive the rename); the writer creates it
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.{uuid.uuid4().hex[:12]}.tmp{path.suffix}")
    try:
        yield tmp
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)


def write_atomic(path: str | os.PathLike, data: str | bytes) -> Path:
    """Write ``data`` (text as UTF-8) to ``path`` atomically; returns ``path``."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_bytes(data.encode("utf-8") if isinstance(data, str) else data)
    return path


@contextlib.contextmanager
def staged_files(directory: str | os.PathLike) -> Iterator[Path]:
    """A set of files written as one: the block writes them into the yielded temporary folder inside
    ``directory``; when it succeeds every file moves into ``directory`` (``os.replace``, with SIGINT and
    SIGTERM held back meanwhile, so an interrupt leaves all of them or none), otherwise none does.
    The temporary folder is removed either way. Creating it is also the check that ``directory`` is
    writable, so call this before the expensive work."""
    import shutil
    import signal
    import tempfile

    directory = Path(directory)
    stage = Path(tempfile.mkdtemp(prefix=".staging-", dir=directory))
    try:
        yield stage
        files = sorted(p for p in stage.iterdir() if p.is_file() and not p.name.startswith("."))
        for f in files:
            with open(f, "rb") as fh:
                os.fsync(fh.fileno())
        held = {signal.SIGINT, signal.SIGTERM}
        old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
        try:
            for f in files:
                os.replace(f, directory / f.name)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
        _fsync_dir(directory)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
