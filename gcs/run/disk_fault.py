"""Write errors of a run folder's files (a full disk), recorded once and raised once.

The files of a flight are written from several threads: the link's receive threads (the
.tlogs), whatever emits an event (the journal) and the flight itself (state.json, reports).
A write error must never kill a receive thread, so the writers do not raise: they record the
error here and stop writing that file. The flight takes the first recorded error once
(:meth:`DiskFault.raise_pending`, called where it polls) and ends on it: hold, land, write
what can still be written, exit 1 with this reason.
"""

from __future__ import annotations

import errno
import threading
from pathlib import Path

from gcs.errors import OutputError

_FULL = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG}
"""errno values that mean the disk (or the quota, or the file-size limit) is full."""


class DiskFullError(OutputError):
    """A file of the run could not be written (disk full, quota, I/O error): the flight
    ends on it with exit code 1 (not bad input)."""

    exit_code = 1


def is_full(exc: OSError) -> bool:
    """True if the error means the disk (or quota, or file-size limit) is full."""
    return exc.errno in _FULL


def describe(path: Path, exc: OSError) -> str:
    """One line: ``disk full: PATH: No space left on device`` (or what else went wrong)."""
    why = exc.strerror or type(exc).__name__
    what = "disk full" if is_full(exc) else "cannot write"
    return f"{what}: {path}: {why}"


class DiskFault:
    """The first write error of one run folder; thread-safe."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._error: DiskFullError | None = None
        self._taken = False

    @property
    def error(self) -> DiskFullError | None:
        """The first recorded error (None: every write so far succeeded)."""
        with self._lock:
            return self._error

    def record(self, path: Path, exc: OSError | str) -> DiskFullError:
        """Remember a write error (an OSError, or a line saying what failed; only the first
        is kept); returns the one kept."""
        with self._lock:
            if self._error is None:
                line = exc if isinstance(exc, str) else describe(path, exc)
                self._error = DiskFullError(line)
            return self._error

    def take(self) -> DiskFullError | None:
        """The recorded error, the first time it is asked for after it happened; else None."""
        with self._lock:
            if self._error is None or self._taken:
                return None
            self._taken = True
            return self._error

    def raise_pending(self) -> None:
        """Raise the recorded error once (the flight then ends on it); later calls pass."""
        error = self.take()
        if error is not None:
            raise error
