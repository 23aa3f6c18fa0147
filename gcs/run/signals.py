"""SIGTERM and SIGHUP handled like Ctrl-C, so a ground station that is told to stop (a
shutdown, ``kill``, a closed terminal) lands its vehicles and writes its outputs first.

:func:`terminate_as_interrupt` (``gcs fly``): the first SIGTERM or SIGHUP raises
KeyboardInterrupt in the main thread, which the flight handles as Ctrl-C (hold, land, write
report.json, the events and state.json); later ones are ignored, because a closed terminal
sends SIGHUP twice (the kernel and the shell) and a second "Ctrl-C" would cut the landing
short; a real Ctrl-C still does. :func:`call_on_terminate` (``gcs tui``): both signals call
a function instead (the console quits). Both restore the previous handlers on exit. A
terminal that hung up fails every write (EIO), also before SIGHUP arrives: after SIGHUP, and
on such a write by a listener wrapped in :func:`survive_hangup`, standard output and error
are pointed at /dev/null, so writing progress never fails the landing.
"""

from __future__ import annotations

import contextlib
import errno
import os
import signal
from collections.abc import Callable, Iterator
from types import FrameType
from typing import Any

TERMINATING = (signal.SIGTERM, signal.SIGHUP)
"""The signals handled like Ctrl-C."""


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, delivered as the KeyboardInterrupt that Ctrl-C raises."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def detach_hung_up_terminal() -> None:
    """Point stdout and stderr at /dev/null if they are a terminal that hung up (writes
    would fail with EIO)."""
    for fd in (1, 2):
        try:
            os.write(fd, b"")  # a hung-up terminal: EIO; a pipe nobody reads: EPIPE
        except OSError:
            with contextlib.suppress(OSError):
                null = os.open(os.devnull, os.O_WRONLY)
                os.dup2(null, fd)
                os.close(null)


def survive_hangup(listener: Callable[[Any], None]) -> Callable[[Any], None]:
    """``listener`` (one that writes to the terminal, as gcs fly's progress view), made
    harmless once its terminal hung up: the write's EIO (or EPIPE) detaches stdout and
    stderr to /dev/null and the event is dropped from the screen (the journal has it), so
    a closed terminal never fails the landing, whether the write comes before SIGHUP or
    after."""

    def guarded(event: Any) -> None:
        try:
            listener(event)
        except OSError as exc:
            if exc.errno not in (errno.EIO, errno.EPIPE):
                raise
            detach_hung_up_terminal()

    return guarded


@contextlib.contextmanager
def call_on_terminate(callback: Callable[[int], None]) -> Iterator[list[int]]:
    """Within the block, SIGTERM and SIGHUP call ``callback(signum)`` (in the main thread);
    yields the list of the signals received."""
    received: list[int] = []

    def handler(signum: int, frame: FrameType | None) -> None:
        received.append(signum)
        if signum == signal.SIGHUP:
            detach_hung_up_terminal()
        callback(signum)

    previous = {sig: signal.signal(sig, handler) for sig in TERMINATING}
    try:
        yield received
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


@contextlib.contextmanager
def terminate_as_interrupt() -> Iterator[list[int]]:
    """Within the block, the first SIGTERM or SIGHUP raises :class:`Terminated` (a
    KeyboardInterrupt); later ones are only recorded. Yields the signals received."""

    def interrupt(signum: int) -> None:
        if len(received) == 1:
            raise Terminated(signum)

    with call_on_terminate(interrupt) as received:
        yield received
