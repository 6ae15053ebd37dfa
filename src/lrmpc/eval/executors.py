"""Where the tasks of a run execute: a local ``spawn`` process pool or a Ray cluster, behind one interface.

A *task* is a tuple of arguments for a module-level function ``task_fn`` (``task_fn(*task)``) that
turns its own application errors into a result (like :func:`lrmpc.eval.runner.run_one`, which
returns an ``outcome: "error"`` record). An executor runs the tasks and hands ``(index, result)``
pairs back **to the calling process, in completion order**; the caller alone writes files, so the
local pool and Ray give the same ``episodes.jsonl``, append-as-you-go and resume semantics::

    with make_executor("ray", workers=None, address="auto") as ex:
        for i, result in ex.imap_unordered(task_fn, tasks, on_lost=lambda task, exc: error_row(task, exc)):
            append(result)

or, in one call, :func:`run_tasks`. A task whose *worker* is lost (the process was killed, the node
died) is what ``on_lost(task, exc)`` is for:

- ``ray``: Ray re-runs it up to ``max_retries`` times (Ray's ``max_retries``, system failures only;
  application exceptions are not retried, and ``task_fn`` does not raise them anyway), then
  ``on_lost`` turns it into a result (an error row): it is never dropped and the run continues.
- ``local``: a killed worker breaks the whole process pool; the tasks that were running are re-run
  one at a time in fresh processes, up to ``max_retries`` more times each, then ``on_lost``; the
  rest continue in a new pool (:class:`LocalExecutor`). Only a pool whose workers keep dying with
  no task running raises :class:`PoolBroken`.

Ray is imported only when the ``ray`` backend is used; without it, :class:`RayNotInstalled` (an
``ImportError``) says ``pip install lrmpc[ray]``.

``address`` (Ray only; see ``docs/ray.md``):

- ``"auto"`` (default): connect to a running cluster if there is one, else start a local one.
  "Running cluster" is looked up as Ray itself does for ``ray.init()`` without an address: the
  ``RAY_ADDRESS`` environment variable if set, else the cluster last started with ``ray start`` on
  this machine (Ray's ``/tmp/ray/ray_current_cluster`` file). That address is connected to only if
  its port answers (a stale file from a stopped cluster would otherwise make ``ray.init`` retry for
  minutes); otherwise a new local instance is started (``num_cpus=workers``, no dashboard, Ray usage
  statistics off unless ``RAY_USAGE_STATS_ENABLED`` says otherwise) and shut down at the end.
  (Ray's own ``ray.init(address="auto")`` differs: it never starts a local instance and raises
  ``ConnectionError`` when it finds no cluster.)
- ``"local"``: always start a new local instance.
- ``"HOST:PORT"`` (the GCS address ``ray start --head`` prints) or ``"ray://HOST:10001"`` (Ray
  Client): that cluster or an error; ``HOST:PORT`` is checked to answer first, so a wrong address
  fails within seconds.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import logging
import multiprocessing
import os
import signal
import socket
import subprocess
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from lrmpc.eval.ray_reaper import start_reaper, stop_reaper

BACKENDS = ("local", "ray")
START_METHOD = "spawn"
#: Ray re-runs a task whose worker died this many times before it becomes an error row.
DEFAULT_MAX_RETRIES = 2
RAY_INSTALL_HINT = "pip install lrmpc[ray]"

Task = tuple
OnLost = Callable[[Task, BaseException], Any]


class RayNotInstalled(ImportError):
    """``--backend ray`` without Ray installed."""


class PoolBroken(RuntimeError):
    """A local worker process died; the pool cannot continue (``task`` is one that was running)."""

    def __init__(self, message: str, task: Task):
        super().__init__(message)
        self.task = task


class TaskLost(RuntimeError):
    """A task whose worker died more often than allowed (raised when no ``on_lost`` is given)."""

    def __init__(self, task: Task, cause: BaseException):
        super().__init__(f"task {task!r} was lost: {type(cause).__name__}: {cause}")
        self.task = task
        self.cause = cause


def import_ray():
    """``import ray``, or :class:`RayNotInstalled` with the one line that says how to install it."""
    try:
        import ray
    except ImportError as exc:
        raise RayNotInstalled(f"--backend ray needs Ray, which is not installed: {RAY_INSTALL_HINT}") from exc
    return ray


def check_backend(backend: str) -> None:
    """``ValueError`` for an unknown backend name, :class:`RayNotInstalled` for ``ray`` without Ray."""
    if backend not in BACKENDS:
        raise ValueError(f"--backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend == "ray":
        import_ray()


def make_executor(
    backend: str = "local", *, workers: int | None = None, address: str = "auto", max_retries: int = DEFAULT_MAX_RETRIES
):
    """The executor for ``backend`` (use it as a context manager). ``workers``: tasks running at once
    (local: processes, default 1 = in-process; ray: at most that many in flight and the CPUs of a
    locally started instance, default all of the cluster's CPUs)."""
    check_backend(backend)
    if backend == "ray":
        return RayExecutor(workers=workers, address=address, max_retries=max_retries)
    return LocalExecutor(workers=1 if workers is None else workers, max_retries=max_retries)


def run_tasks(
    task_fn: Callable,
    tasks: Sequence[Task],
    *,
    backend: str = "local",
    workers: int | None = None,
    address: str = "auto",
    max_retries: int = DEFAULT_MAX_RETRIES,
    on_result: Callable[[int, Any], None] | None = None,
    on_lost: OnLost | None = None,
) -> int:
    """Run ``task_fn(*task)`` for every task; ``on_result(index, result)`` is called in this process for
    each, in completion order. Returns the number of results. See the module docstring."""
    n = 0
    with make_executor(backend, workers=workers, address=address, max_retries=max_retries) as ex:
        results = ex.imap_unordered(task_fn, tasks, on_lost=on_lost)
        with contextlib.closing(results):  # closed at once on an interrupt: the workers stop
            for i, result in results:
                n += 1
                if on_result is not None:
                    on_result(i, result)
    return n


#: Ray errors that mean the task's process or node went away (not that the task itself raised).
WORKER_DEATH_ERRORS = frozenset(
    {"WorkerCrashedError", "NodeDiedError", "OutOfMemoryError", "LocalRayletDiedError", "ObjectLostError"}
    | {"BrokenProcessPool"}
)


def is_worker_death(exc: BaseException) -> bool:
    """Whether ``exc`` (from a task) says its worker process or node died."""
    return any(cls.__name__ in WORKER_DEATH_ERRORS for cls in type(exc).__mro__)


def _lost(on_lost: OnLost | None, task: Task, exc: BaseException):
    if on_lost is None:
        raise TaskLost(task, exc) from exc
    return on_lost(task, exc)


# --------------------------------------------------------------------------------------------------
# Local: in-process for one worker, else a spawn process pool


_STATES = None  # in a local worker: the shared per-task state array (0 queued, 1 started, 2 finished)


def _worker_init(parent_pid: int, states=None) -> None:
    """Ignore Ctrl-C (the parent handles it) and exit as soon as the parent process is gone."""
    global _STATES
    _STATES = states
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch():
        while True:
            if os.getppid() != parent_pid:
                os._exit(1)
            time.sleep(0.5)

    threading.Thread(target=watch, name="lrmpc-parent-watch", daemon=True).start()


def _tracked(task_fn: Callable, i: int, *task):
    """``task_fn(*task)``, marking task ``i`` started and finished in the shared state array, so that
    the parent knows which tasks were running when a worker died."""
    if _STATES is not None:
        _STATES[i] = 1
    result = task_fn(*task)
    if _STATES is not None:
        _STATES[i] = 2
    return result


#: BLAS thread-count variables set to 1 (unless already set) for local worker processes: N workers
#: with a multi-threaded BLAS each oversubscribe N cores (docs/studies/tuning.md). (Ray already gives each
#: 1-CPU task one OpenMP thread.)
SINGLE_THREAD_ENV = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def single_thread_blas() -> Iterator[None]:
    """Set :data:`SINGLE_THREAD_ENV` to 1 where unset (inherited by processes spawned meanwhile); restore after."""
    saved = {k: os.environ.get(k) for k in SINGLE_THREAD_ENV}
    for k in SINGLE_THREAD_ENV:
        os.environ.setdefault(k, "1")
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@contextlib.contextmanager
def _stopping(pool: cf.ProcessPoolExecutor) -> Iterator[cf.ProcessPoolExecutor]:
    """``pool`` until the block ends, then shut down. Ended by an exception (an interrupt, or the
    consumer closing the generator early), its workers are terminated first instead of awaited, so
    Ctrl-C and SIGTERM stop the run at once and the pool's queues and semaphores are released."""
    try:
        yield pool
    except BaseException:
        for process in list((getattr(pool, "_processes", None) or {}).values()):  # no public API for this
            with contextlib.suppress(Exception):
                process.terminate()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


class LocalExecutor:
    """``workers == 1`` (or one task): in this process, in order. Otherwise a ``spawn`` process pool whose
    workers exit when this process dies, so a killed run leaves no orphans, and run with one BLAS
    thread each (:func:`single_thread_blas`).

    A worker that dies breaks the whole pool (``concurrent.futures`` cannot continue it). The tasks
    that had started and not finished are then the suspects: each is re-run alone in a fresh
    one-process pool, up to ``max_retries`` more times, and becomes ``on_lost(task, exc)`` if it
    kills that one too; the others go on in a new pool. So, as with Ray, a killed worker costs a
    re-run and a task that always kills its worker becomes an error row; nothing is dropped."""

    name = "local"

    def __init__(self, workers: int = 1, max_retries: int = DEFAULT_MAX_RETRIES):
        self.workers = int(workers)
        self.max_retries = int(max_retries)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return None

    def describe(self) -> dict:
        return {"name": self.name, "workers": self.workers, "start_method": START_METHOD}

    def _pool(self, n: int, states) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(
            max_workers=n,
            mp_context=multiprocessing.get_context(START_METHOD),
            initializer=_worker_init,
            initargs=(os.getpid(), states),
        )

    def imap_unordered(self, task_fn: Callable, tasks: Sequence[Task], *, on_lost: OnLost | None = None) -> Iterator:
        tasks = list(tasks)
        if not tasks:
            return
        if self.workers == 1 or len(tasks) == 1:
            for i, task in enumerate(tasks):
                yield i, task_fn(*task)
            return
        with single_thread_blas():
            yield from self._imap_pool(task_fn, tasks, on_lost)

    def _imap_pool(self, task_fn: Callable, tasks: list[Task], on_lost: OnLost | None) -> Iterator:
        states = multiprocessing.get_context(START_METHOD).Array("b", len(tasks), lock=False)
        remaining = list(range(len(tasks)))
        blind_breaks = 0  # pool breaks in a row with no task running (e.g. a worker that dies on start)
        while remaining:
            done: set[int] = set()
            broken: BaseException | None = None
            with _stopping(self._pool(min(self.workers, len(remaining)), states)) as pool:
                futures = {pool.submit(_tracked, task_fn, i, *tasks[i]): i for i in remaining}
                for future in cf.as_completed(futures):
                    i = futures[future]
                    try:
                        result = future.result()
                    except cf.process.BrokenProcessPool as exc:
                        broken = exc
                        break
                    except Exception as exc:  # e.g. a result that could not be pickled back
                        result = _lost(on_lost, tasks[i], exc)
                    done.add(i)
                    yield i, result
            if broken is None:
                return
            suspects = [i for i in remaining if i not in done and states[i] == 1]
            blind_breaks = 0 if suspects else blind_breaks + 1
            if blind_breaks > self.max_retries:
                raise PoolBroken(f"worker processes keep dying: {broken}", tasks[remaining[0]]) from broken
            for i in suspects:  # alone, so that a task that kills its worker is told from its neighbours
                done.add(i)
                yield i, self._run_alone(task_fn, i, tasks[i], states, on_lost)
            remaining = [i for i in remaining if i not in done]

    def _run_alone(self, task_fn: Callable, i: int, task: Task, states, on_lost: OnLost | None):
        exc: BaseException | None = None
        for _ in range(self.max_retries):
            states[i] = 0
            with _stopping(self._pool(1, states)) as pool:
                try:
                    return pool.submit(_tracked, task_fn, i, *task).result()
                except cf.process.BrokenProcessPool as err:
                    exc = err
                except Exception as err:
                    return _lost(on_lost, task, err)
        return _lost(on_lost, task, exc or cf.process.BrokenProcessPool("the worker process died"))


# --------------------------------------------------------------------------------------------------
# Ray


def ray_address_file() -> str:
    """Where ``ray start`` records the address of the cluster it started (``/tmp/ray/ray_current_cluster``)."""
    try:
        from ray._common.utils import get_ray_address_file

        return get_ray_address_file(None)
    except Exception:  # a Ray version that moved it: Ray's documented default
        return os.path.join(os.environ.get("RAY_TMPDIR") or "/tmp", "ray", "ray_current_cluster")


def _answers(address: str, timeout: float = 2.0) -> bool:
    """Whether ``HOST:PORT`` accepts a TCP connection."""
    host, _, port = address.rpartition(":")
    try:
        with socket.create_connection((host.strip("[]") or "127.0.0.1", int(port)), timeout=timeout):
            return True
    except (OSError, ValueError):
        return False


def find_running_cluster() -> str | None:
    """The address ``--address auto`` connects to: ``RAY_ADDRESS`` if set, else the last ``ray start``
    on this machine, provided its port answers; None means "start a local instance"."""
    env = os.environ.get("RAY_ADDRESS", "").strip()
    if env and env not in ("auto", "local"):
        return env
    try:
        with open(ray_address_file(), encoding="utf-8") as fh:
            recorded = fh.read().strip()
    except OSError:
        return None
    return recorded if recorded and _answers(recorded) else None


class RayExecutor:
    """Each task is one Ray task (``num_cpus=1``, ``max_retries`` for system failures only); the driver
    (this process) keeps at most ``workers`` in flight (all of them when None) and yields results as
    they complete. Connects on ``__enter__``; disconnects, or shuts down the instance it started, on
    ``__exit__``."""

    name = "ray"

    def __init__(self, workers: int | None = None, address: str = "auto", max_retries: int = DEFAULT_MAX_RETRIES):
        self.workers = workers
        self.address = address or "auto"
        self.max_retries = int(max_retries)
        self.started_local = False
        self.connected_to: str | None = None
        self._ray = None
        self._owns_connection = False
        self._reaper: subprocess.Popen | None = None

    # connection -----------------------------------------------------------------------------------

    def __enter__(self):
        ray = self._ray = import_ray()
        if ray.is_initialized():  # the caller connected already (tests, notebooks): use that, leave it open
            self.connected_to = ray.get_runtime_context().gcs_address
            return self
        common = {"log_to_driver": False, "logging_level": logging.WARNING, "configure_logging": True}
        target = self.address
        if target == "auto":
            target = find_running_cluster() or "local"
        elif target != "local" and not target.startswith("ray://") and not _answers(target):
            raise ConnectionError(f"no Ray cluster answers at --address {target} (start one with: ray start --head)")
        if target == "local":
            os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no reporting home on the user's behalf
            self._reaper = start_reaper()
            try:
                with _ray_init_signals():
                    ray.init(address="local", num_cpus=self.workers, include_dashboard=False, **common)
            except BaseException:
                self.__exit__()
                raise
            self.started_local = True
        else:
            with _ray_init_signals():
                ray.init(address=target, **common)
        self._owns_connection = True
        self.connected_to = ray.get_runtime_context().gcs_address
        return self

    def __exit__(self, *exc):
        if self._owns_connection:
            self._ray.shutdown()  # stops the processes of a local instance we started; else disconnects
            self._owns_connection = False
        if self._reaper is not None:
            stop_reaper(self._reaper)
            self._reaper = None
        return None

    def describe(self) -> dict:
        ray = self._ray or import_ray()
        info = {
            "name": self.name,
            "address": self.address,
            "connected_to": self.connected_to,
            "started_local_instance": self.started_local,
            "workers": self.workers,
            "max_retries": self.max_retries,
            "ray_version": ray.__version__,
        }
        if ray.is_initialized():
            info["cluster_cpus"] = ray.cluster_resources().get("CPU")
        return info

    # tasks ----------------------------------------------------------------------------------------

    def imap_unordered(self, task_fn: Callable, tasks: Sequence[Task], *, on_lost: OnLost | None = None) -> Iterator:
        ray = self._ray
        if ray is None:
            raise RuntimeError("RayExecutor is used outside its 'with' block")
        tasks = list(tasks)
        if not tasks:
            return
        remote = ray.remote(num_cpus=1, max_retries=self.max_retries, retry_exceptions=False)(task_fn)
        cap = len(tasks) if self.workers is None else max(1, int(self.workers))
        pending: dict = {}  # ObjectRef -> task index
        next_i = 0
        try:
            while next_i < len(tasks) or pending:
                while next_i < len(tasks) and len(pending) < cap:
                    pending[remote.remote(*tasks[next_i])] = next_i
                    next_i += 1
                ready, _ = ray.wait(list(pending), num_returns=1, timeout=1.0)  # timeout: Ctrl-C stays responsive
                if ready and len(pending) > 1:  # and every other one that is ready now, in one call
                    ready, _ = ray.wait(list(pending), num_returns=len(pending), timeout=0)
                for ref in ready:
                    i = pending.pop(ref)
                    try:
                        result = ray.get(ref)
                    except ray.exceptions.RayError as exc:  # worker died max_retries + 1 times, task raised, ...
                        result = _lost(on_lost, tasks[i], exc)
                    yield i, result
        finally:
            for ref in pending:  # interrupted or aborted: do not leave work running on the cluster
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)


@contextlib.contextmanager
def _ray_init_signals() -> Iterator[None]:
    """Around ``ray.init``: the processes it starts inherit SIGINT as ignored (a terminal's Ctrl-C
    reaches the whole process group, and a local instance's raylet and workers killed by it crash
    the driver instead of letting it shut them down), and where ``lrmpc`` handles SIGTERM
    (:mod:`lrmpc.interrupts`) it keeps doing so (``ray.init`` installs a handler of its own)."""
    from lrmpc import interrupts

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous_int = signal.signal(signal.SIGINT, signal.SIG_IGN)
    previous_term = signal.getsignal(signal.SIGTERM)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous_int)
        if previous_term is interrupts._handler:
            signal.signal(signal.SIGTERM, previous_term)
