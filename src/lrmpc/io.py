"""Atomic file output and provenance.

:func:`atomic_path` is the one place that writes a file atomically: a file is either absent, its
old version, or completely written, with the permissions of a normally created file
(:func:`atomic_directory` the same for a directory of files, a memory-mapped dataset). Every writer
of the project (benchmark config, reports, figures, animations, datasets, checkpoints, weights,
learning curves) goes through it, directly or through :func:`write_atomic`, so a run killed at any
moment never leaves a half-written file behind. (``episodes.jsonl`` grows by fsynced appends,
:class:`lrmpc.eval.records.EpisodeWriter`; it is rewritten as a whole only through here.)

:func:`provenance` is the one description of where a result came from (package version, git
commit, Python, numpy, platform) that configs, manifests and checkpoints record.
"""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import BinaryIO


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
    temporary file is removed and ``path`` is left as it was. An ``OSError`` (disk full, no
    permission) names ``path``, the file asked for, not the temporary one."""
    path = Path(path)
    # a fresh unique name (not mkstemp, whose 0600 mode would survive the rename); the writer creates it
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.{uuid.uuid4().hex[:12]}.tmp{path.suffix}")
    try:
        yield tmp
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and exc.errno is not None:
            raise named_os_error(exc, path) from exc
        raise
    _fsync_dir(path.parent)


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a new temporary directory next to ``path``; when the block succeeds, move it onto
    ``path`` (a directory already there is moved aside first and removed after). The caller fsyncs
    the files it writes. On an exception the temporary directory is removed and ``path`` is left as
    it was."""
    import shutil

    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:12]}.tmp")
    old = tmp.with_name(tmp.name + ".old")
    try:
        tmp.mkdir()
        yield tmp
        if path.exists():
            os.replace(path, old)
        os.replace(tmp, path)
    except BaseException as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        if old.exists() and not path.exists():
            os.replace(old, path)
        if isinstance(exc, OSError) and exc.errno is not None:
            raise named_os_error(exc, path) from exc
        raise
    _fsync_dir(path.parent)
    shutil.rmtree(old, ignore_errors=True)


def named_os_error(exc: OSError, path: str | os.PathLike) -> OSError:
    """``exc`` again, naming ``path`` (``[Errno 28] No space left on device: 'PATH'``)."""
    return type(exc)(exc.errno, exc.strerror, str(path))


def write_atomic(path: str | os.PathLike, data: str | bytes | Callable[[BinaryIO], object]) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_path`); returns ``path``. ``data``: text
    (written as UTF-8), bytes, or a function that writes into the binary file object it is given
    (``lambda f: torch.save(obj, f)``)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        if callable(data):
            with open(tmp, "wb") as fh:
                data(fh)
        else:
            tmp.write_bytes(data.encode("utf-8") if isinstance(data, str) else data)
    return path


def git_commit(cwd: str | os.PathLike | None = None) -> str | None:
    """``git rev-parse HEAD`` of the source tree of this package (or of ``cwd``), or None when not available."""
    import subprocess

    here = Path(cwd) if cwd is not None else Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    commit = out.stdout.strip()
    return commit if out.returncode == 0 and commit else None


def provenance(*, commit: bool = True, libraries: tuple[str, ...] = ("numpy",)) -> dict:
    """Where a result comes from: ``lrmpc_version``, ``git_commit`` (when ``commit``), ``python``,
    ``platform`` and ``<library>`` versions of the already importable ``libraries`` (None if absent)."""
    import importlib.metadata
    import platform

    from lrmpc import __version__

    out: dict = {"lrmpc_version": __version__}
    if commit:
        out["git_commit"] = git_commit()
    out["python"] = platform.python_version()
    for name in libraries:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    out["platform"] = platform.platform()
    return out


@contextlib.contextmanager
def staged_files(directory: str | os.PathLike, names) -> Iterator[dict[str, Path]]:
    """A set of files written as one: yields ``{name: temporary path}`` for each of ``names`` (files of
    ``directory``); when the block succeeds every file is moved into place (:func:`atomic_path`, with
    SIGINT and SIGTERM held back meanwhile, so an interrupt leaves all of them or none), otherwise
    none is. First checks that ``directory`` is writable (an ``OSError`` naming it), so enter this
    before the expensive work."""
    import signal
    import tempfile

    directory = Path(directory)
    try:
        with tempfile.TemporaryFile(dir=directory):  # an unnamed file: nothing is left behind
            pass
    except OSError as exc:
        raise named_os_error(exc, directory) from exc
    held = None
    with contextlib.ExitStack() as restore:
        restore.callback(lambda: held is not None and signal.pthread_sigmask(signal.SIG_SETMASK, held))
        with contextlib.ExitStack() as files:
            paths = {name: files.enter_context(atomic_path(directory / name)) for name in names}
            yield paths
            held = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        # here every file has been moved into place
