"""The simulator's own log writes (run logs, tlogs, stats under ``--log-dir``) on a disk that
fills: one line on stderr, that file is no longer written, and the vehicles fly on.

A log is a record, not a part of the flight: a worker that died of ENOSPC would make its
vehicles vanish mid-air.
"""

from __future__ import annotations

import contextlib
import sys
from typing import IO, AnyStr


def log_failed(what: str, exc: OSError) -> None:
    """One line on stderr (which may be on the full disk too: then nothing)."""
    with contextlib.suppress(OSError, ValueError):
        print(f"sitl-sim: {what}: {exc.strerror or exc}: no longer written", file=sys.stderr)


def write_log(fh: IO[AnyStr], data: AnyStr, *, flush: bool = True) -> bool:
    """Write (and flush) ``data``; False (file closed, one line on stderr) on a write error:
    the caller then drops the file."""
    try:
        fh.write(data)
        if flush:
            fh.flush()
    except OSError as exc:
        log_failed(str(getattr(fh, "name", "log")), exc)
        with contextlib.suppress(OSError):  # closing flushes the buffer again
            fh.close()
        return False
    return True
