"""Ctrl-C never leaves a model with deleted buffers.

The training calls donate the model's state and replay storage to XLA: their input buffers are deleted when
the call runs, and the model holds valid arrays again only once the call's outputs are assigned. A
KeyboardInterrupt raised between the two (Python runs signal handlers between bytecodes, so right after the
call returns is as likely as anywhere) would leave the model pointing at deleted arrays: ``predict``, ``save``
and ``learn`` would all fail. Inside :func:`critical_section` a SIGINT is recorded and raised when the section
ends, after the assignment; everywhere else it interrupts at once, as usual.

``learn()`` installs the recording handler once for the whole run (:func:`interrupt_guard`), so a critical
section costs two integer updates; outside a guard a section installs the handler itself. Only the main thread
receives signals; in other threads both are no-ops. A SIGINT handler the user installed is kept: it is called
(later, for a deferred signal) instead of raising KeyboardInterrupt.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any

__all__ = ["critical_section", "guarded_section", "interrupt_guard"]


class _Guard:
    """The state of the one SIGINT handler of the process (signals are per process)."""

    installed = False
    depth = 0  # nesting of critical sections
    pending: tuple[int, FrameType | None] | None = None
    previous: Any = None


def _deliver(signum: int, frame: FrameType | None) -> None:
    previous = _Guard.previous
    if callable(previous):
        previous(signum, frame)
    elif previous != signal.SIG_IGN:
        raise KeyboardInterrupt


def _handle(signum: int, frame: FrameType | None) -> None:
    if _Guard.depth > 0:
        _Guard.pending = (signum, frame)  # the first one wins; a second Ctrl-C inside a section adds nothing
        return
    _deliver(signum, frame)


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextmanager
def interrupt_guard() -> Iterator[None]:
    """Install the deferring SIGINT handler for the duration of the block (nested guards reuse the outer one)."""
    if _Guard.installed or not _in_main_thread():
        yield
        return
    _Guard.previous = signal.signal(signal.SIGINT, _handle)
    _Guard.installed = True
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, _Guard.previous)
        _Guard.installed = False
        pending, _Guard.pending = _Guard.pending, None
        if pending is not None:
            _deliver(*pending)


class _Section:
    """A critical section (a class, not a generator: it is entered on every env step inside ``learn()``)."""

    __slots__ = ("_install", "_owns", "_active")

    def __init__(self, install: bool) -> None:
        self._install = install
        self._owns = False
        self._active = False

    def __enter__(self) -> None:
        if not _Guard.installed:
            if not (self._install and _in_main_thread()):
                return
            _Guard.previous = signal.signal(signal.SIGINT, _handle)
            _Guard.installed = self._owns = True
        _Guard.depth += 1
        self._active = True

    def __exit__(self, *exc: object) -> None:
        if not self._active:
            return
        self._active = False
        _Guard.depth -= 1
        if self._owns:
            signal.signal(signal.SIGINT, _Guard.previous)
            _Guard.installed = self._owns = False
        if _Guard.depth == 0 and _Guard.pending is not None:
            pending, _Guard.pending = _Guard.pending, None
            _deliver(*pending)


def critical_section() -> _Section:
    """Defer SIGINT until the block ends: wrap a donating compiled call together with the assignment of its results
    (outside :func:`interrupt_guard` the section installs the handler itself, at the cost of two system calls)."""
    return _Section(install=True)


def guarded_section() -> _Section:
    """:func:`critical_section` inside a guard, nothing outside one: for calls that donate nothing but whose
    dispatch runs Python callbacks (static arguments' ``__eq__``, pytree flattening) in which JAX would turn a
    KeyboardInterrupt into a ValueError; ``predict()`` outside ``learn()`` stays free of system calls."""
    return _Section(install=False)
