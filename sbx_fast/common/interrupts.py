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

__all__ = ["critical_section", "interrupt_guard"]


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


@contextmanager
def critical_section() -> Iterator[None]:
    """Defer SIGINT until the block ends: wrap a donating compiled call together with the assignment of its results."""
    if not _Guard.installed:
        if not _in_main_thread():
            yield
            return
        with interrupt_guard(), critical_section():
            yield
        return
    _Guard.depth += 1
    try:
        yield
    finally:
        _Guard.depth -= 1
        if _Guard.depth == 0 and _Guard.pending is not None:
            pending, _Guard.pending = _Guard.pending, None
            _deliver(*pending)
