"""Signals as events: SIGINT, SIGTERM and SIGHUP become a flag the main loop checks.

Every long command (``sim``, ``replay``, ``study``, ``reproduce``, ``bench``) enters
:func:`stop_on_signals` at its start. Its handlers replace whatever the process inherited,
including a SIGINT *ignored* on entry (a command started with ``&`` from a non-interactive
shell), and they only record the signal: no ``KeyboardInterrupt`` is raised, so none can be
lost in a ``__del__`` or a ``finally`` of a library (``distributed``'s ``Future.__del__``
printed ``Exception ignored in ... KeyboardInterrupt`` and the study went on). The loops
(the step loops of both engines, the study's wait for points, replay's publishing) look at
:attr:`StopRequest.signal`, stop at the end of their current unit of work, save what is done,
and the command ends with :attr:`StopRequest.exit_code`: 128 + the signal (130 for SIGINT,
143 for SIGTERM, 129 for SIGHUP), the shell's convention.

The context is re-entrant: entered again while active (a run started by a command that already
handles signals), it yields the same request, so a signal is seen by every level. Outside the
main thread (a Dask worker's task thread) signals cannot be handled: the request stays unset.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["STOP_SIGNALS", "StopRequest", "active_request", "exit_code_of", "stop_on_signals"]

# SIGHUP: the terminal went away; it stops a run as SIGTERM does.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def exit_code_of(signum: int) -> int:
    """The exit status a command stopped by ``signum`` ends with (the shell's 128 + N)."""
    return 128 + int(signum)


class StopRequest:
    """The first stop signal received (``signal``), and how many arrived (``count``)."""

    def __init__(self) -> None:
        self.signal: int | None = None
        self.count = 0

    def __call__(self, signum: int, frame: object) -> None:
        if self.signal is None:
            self.signal = signum
        self.count += 1

    @property
    def requested(self) -> bool:
        return self.signal is not None

    @property
    def exit_code(self) -> int:
        """130 for SIGINT, 143 for SIGTERM, 129 for SIGHUP; 0 when no signal came."""
        return 0 if self.signal is None else exit_code_of(self.signal)

    @property
    def name(self) -> str:
        return "" if self.signal is None else signal.Signals(self.signal).name


_active: StopRequest | None = None


def active_request() -> StopRequest | None:
    """The request of the :func:`stop_on_signals` block this process is in, if any."""
    return _active


@contextmanager
def stop_on_signals() -> Iterator[StopRequest]:
    """Handle :data:`STOP_SIGNALS` as a flag for the block (see the module docstring)."""
    global _active
    if _active is not None:
        yield _active
        return
    stop = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    previous = {sig: signal.signal(sig, stop) for sig in STOP_SIGNALS}
    _active = stop
    try:
        yield stop
    finally:
        _active = None
        for sig, handler in previous.items():
            signal.signal(sig, handler)
