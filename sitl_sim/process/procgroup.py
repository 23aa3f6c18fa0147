"""Processes and process groups of a simulator, read from /proc and signalled (stdlib only).

Shared by :mod:`sitl_sim.testing.fleet_process` (a Fleet's simulator) and
``gcs.run.sim_launcher`` (the
embedded simulator of ``gcs fly``), which imports nothing heavier from sitl_sim.
"""

from __future__ import annotations

import contextlib
import os
import signal
import time
from collections.abc import Callable, Iterator
from pathlib import Path


def pid_alive(pid: int) -> bool:
    """True if a process with this id exists and is not a zombie."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    with contextlib.suppress(OSError, IndexError):
        stat = Path(f"/proc/{pid}/stat").read_text()
        return stat.rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    return True


def _live_stats() -> Iterator[tuple[int, list[str]]]:
    """(pid, the /proc stat fields after the command name) of every live process."""
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if len(fields) > 2 and fields[0] not in ("Z", "X"):
            yield int(stat.parent.name), fields


def group_pids(pgid: int) -> list[int]:
    """Live (non-zombie) processes of process group ``pgid``, read from /proc."""
    return sorted(pid for pid, fields in _live_stats() if int(fields[2]) == pgid)


def child_pids(ppid: int) -> list[int]:
    """Live (non-zombie) children of process ``ppid``, read from /proc."""
    return sorted(pid for pid, fields in _live_stats() if int(fields[1]) == ppid)


def kill_group(pgid: int, sig: int = signal.SIGKILL) -> None:
    """Send ``sig`` to every process of group ``pgid`` (nothing if it is gone)."""
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pgid, sig)


def wait_until(done: Callable[[], bool], timeout_s: float, poll_s: float = 0.05) -> bool:
    """Poll ``done()`` until it is true or ``timeout_s`` passed; returns its last value."""
    deadline = time.monotonic() + timeout_s
    while not done():
        if time.monotonic() >= deadline:
            return False
        time.sleep(poll_s)
    return True


def stop_process_group(pid: int, timeout_s: float = 10.0) -> None:
    """Stop a simulator that leads its own process group: SIGINT (it stops its workers),
    then SIGTERM, then SIGKILL of whatever is left of the group."""
    for sig, wait_s in ((signal.SIGINT, timeout_s), (signal.SIGTERM, 3.0)):
        if not pid_alive(pid):
            break
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.kill(pid, sig)
        wait_until(lambda: not pid_alive(pid), wait_s)
    if not pid_alive(pid):  # its workers and the resource tracker exit by themselves
        wait_until(lambda: not group_pids(pid), 3.0)
    if group_pids(pid):
        kill_group(pid)
        wait_until(lambda: not group_pids(pid), 3.0)
