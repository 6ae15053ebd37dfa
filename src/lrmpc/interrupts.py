"""SIGINT and SIGTERM as one exception, :class:`Interrupted`, that no solver can swallow.

Python turns SIGINT into ``KeyboardInterrupt`` and lets SIGTERM kill the process at once (no
cleanup: a process pool's semaphores leak, nothing is said). And CasADi checks for signals inside
its solvers, *consumes* the ``KeyboardInterrupt`` and returns a failed solve instead (IPOPT's
``NonIpopt_Exception_Thrown``), which a control loop then treats as one more solver failure.

:func:`install` (called by the ``lrmpc`` command, and by :class:`lrmpc.planning.mpc.solver.NlpSolver`
when the process still has Python's default SIGINT handler) replaces both handlers by one that
counts the signal and raises :class:`Interrupted` (a ``KeyboardInterrupt``, so every existing
``except KeyboardInterrupt`` clean-up runs). Code that calls into a library that may swallow the
exception (any CasADi call: its Python conversions run inside C++ ``try`` blocks) runs it under
:func:`unswallowed`, as a ``with`` block or a decorator::

    with interrupts.unswallowed():
        out = solver(...)  # a signal that arrives (and is swallowed) in here is raised at the end

A library may also swallow the signal and raise an error of its own instead (CasADi's fatrop
interface turns it into a ``RuntimeError`` "Error in Function::call"), which a caller's
``except Exception`` would absorb: :func:`unswallowed` raises :class:`Interrupted` in its place,
from that error.

The exit status of an interrupted command is ``128 + signal number``: 130 for SIGINT, 143 for SIGTERM.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

#: The signals turned into :class:`Interrupted`.
SIGNALS = (signal.SIGINT, signal.SIGTERM)

_count = 0  # signals received by _handler in this process
_last = signal.SIGINT  # the last of them


class Interrupted(KeyboardInterrupt):
    """The process received ``signum`` (SIGINT or SIGTERM); ``exit_code`` is ``128 + signum``."""

    def __init__(self, signum: int = signal.SIGINT):
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


def exit_code(exc: BaseException) -> int:
    """The exit status for an interrupt: ``128 + signum``. A plain ``KeyboardInterrupt`` (a library
    that re-raised the signal as one, as Ray's ``wait`` does) is the last signal counted, else SIGINT."""
    if isinstance(exc, Interrupted):
        return exc.exit_code
    return 128 + (_last if _count else signal.SIGINT)


def _handler(signum, frame) -> None:
    global _count, _last
    _count += 1
    _last = signum
    raise Interrupted(signum)


def installed() -> bool:
    """Whether :func:`install`'s handler handles SIGINT in this process."""
    return signal.getsignal(signal.SIGINT) is _handler


def install(signals=SIGNALS) -> dict:
    """Handle ``signals`` (default SIGINT and SIGTERM) with :func:`_handler` (main thread only;
    elsewhere a no-op). A signal this process inherited as ignored (a background job's SIGINT,
    ``nohup``) stays ignored. Returns the handlers replaced, for :func:`restore`."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    replaced = {}
    for sig in signals:
        previous = signal.getsignal(sig)
        if previous is not signal.SIG_IGN:
            replaced[sig] = signal.signal(sig, _handler)
    return replaced


def restore(replaced: dict) -> None:
    """Put back the handlers :func:`install` replaced."""
    for sig, handler in replaced.items():
        signal.signal(sig, handler if handler is not None else signal.SIG_DFL)


def install_if_default() -> None:
    """For library use: count SIGINT where it still has Python's default handler (which raises
    ``KeyboardInterrupt``, as :func:`_handler` does). A process that ignores SIGINT (a pool worker)
    or set its own handler keeps it, and SIGTERM is left alone."""
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        install((signal.SIGINT,))


@contextlib.contextmanager
def unswallowed() -> Iterator[None]:
    """Raise :class:`Interrupted` at the end of the block if a signal arrived during it and the
    block did not raise it, whether the block returned or raised an ``Exception`` (the error a
    library raised in the signal's place; see the module docstring). Nests; also a decorator."""
    install_if_default()
    start = _count
    try:
        yield
    except Exception as exc:
        if _count != start:
            raise Interrupted(_last) from exc
        raise
    raise_if_since(start)


def count() -> int:
    """Signals :func:`_handler` has received in this process so far (for :func:`raise_if_since`)."""
    return _count


def raise_if_since(start: int) -> None:
    """Raise :class:`Interrupted` if a signal arrived since :func:`count` was ``start``, whether or
    not something swallowed it: a control loop calls it once per step, so a signal swallowed
    anywhere in a planner's step (not only in a wrapped solver call) still stops the loop."""
    if _count != start:
        raise Interrupted(_last)
