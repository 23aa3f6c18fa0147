"""Start and stop ``sitl-sim`` processes for tests, one port offset per test.

``start_sim(args, port_offset, n_vehicles=N)`` launches ``python -m sitl_sim.cli`` in its
own session, waits until every vehicle heartbeats (and, with ``wait_armable``, reports the
PREARM_CHECK health bit, i.e. its NMPC solver is loaded) on the ground-station port
14550 + offset, and returns a ``SimHandle``. ``handle.stop()`` (also on ``with`` exit and at
interpreter exit) sends SIGTERM, waits, and kills the whole process group if needed, so no
process outlives a test. Issue 7 turns this into the public ``sitl_sim.Fleet`` API.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType

from pymavlink.dialects.v20 import common as mavlink2

PREARM_CHECK = 0x10000000
_LIVE: set[SimHandle] = set()


@dataclass(eq=False)
class SimHandle:
    """A running simulator."""

    proc: subprocess.Popen[bytes]
    port_offset: int
    n_vehicles: int
    log_dir: Path | None
    output: list[str] = field(default_factory=list)

    def api_port(self, i: int) -> int:
        """Port a client listens on for vehicle i (udpin)."""
        return 14540 + self.port_offset + i

    def vehicle_port(self, i: int) -> int:
        """Port vehicle i listens on."""
        return 14580 + self.port_offset + i

    @property
    def gcs_port(self) -> int:
        """Ground-station port every vehicle also sends to."""
        return 14550 + self.port_offset

    def alive(self) -> bool:
        """True while the simulator runs."""
        return self.proc.poll() is None

    def stop(self, timeout_s: float = 10.0) -> int:
        """SIGTERM, wait, then kill the process group; returns the exit code."""
        _LIVE.discard(self)
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.proc.wait(timeout_s)
        code = self.proc.wait(timeout_s)
        deadline = time.monotonic() + 2.0
        while self.group_alive() and time.monotonic() < deadline:
            time.sleep(0.05)  # workers and multiprocessing's resource tracker exiting
        _kill_group(self.proc.pid)
        return code

    def group_alive(self) -> bool:
        """True while any live (non-zombie) process of the simulator's session remains."""
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                fields = stat.read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[2]) == self.proc.pid and fields[0] != "Z":
                return True
        return False

    def __enter__(self) -> SimHandle:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()


def _kill_group(pgid: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pgid, signal.SIGKILL)


def port_offset(k: int) -> int:
    """A port offset for test number k, distinct per pytest-xdist worker."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    index = int(worker[2:]) if worker[2:].isdigit() else 0
    return 1000 + 2000 * index + 100 * k


def start_sim(
    args: list[str],
    port_offset: int,
    n_vehicles: int,
    log_dir: Path | None = None,
    wait_armable: bool = True,
    timeout_s: float = 120.0,
    stderr_path: Path | None = None,
) -> SimHandle:
    """Start ``sitl-sim ARGS --port-offset K`` and wait for every vehicle."""
    cmd = [sys.executable, "-m", "sitl_sim.cli", *args, "--port-offset", str(port_offset)]
    if log_dir is not None:
        cmd += ["--log-dir", str(log_dir)]
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 14550 + port_offset))
    stderr = stderr_path.open("wb") if stderr_path is not None else None
    try:
        proc = subprocess.Popen(cmd, start_new_session=True, stderr=stderr)
    finally:
        if stderr is not None:
            stderr.close()
    handle = SimHandle(proc, port_offset, n_vehicles, log_dir)
    _LIVE.add(handle)
    try:
        _wait_vehicles(handle, sock, wait_armable, timeout_s)
    except BaseException:
        handle.stop()
        raise
    finally:
        sock.close()
    return handle


def _wait_vehicles(handle: SimHandle, sock: socket.socket, armable: bool, timeout_s: float) -> None:
    mav = mavlink2.MAVLink(None)
    mav.robust_parsing = True
    seen: set[int] = set()
    ready: set[int] = set()
    deadline = time.monotonic() + timeout_s
    sock.settimeout(0.2)
    while time.monotonic() < deadline:
        if not handle.alive():
            raise RuntimeError(f"sitl-sim exited with code {handle.proc.returncode}")
        try:
            data = sock.recv(65535)
        except TimeoutError:
            continue
        for msg in mav.parse_buffer(data) or ():
            kind = msg.get_type()
            if kind == "HEARTBEAT":
                seen.add(msg.get_srcSystem())
            elif kind == "SYS_STATUS" and msg.onboard_control_sensors_health & PREARM_CHECK:
                ready.add(msg.get_srcSystem())
        if len(seen) >= handle.n_vehicles and (not armable or len(ready) >= handle.n_vehicles):
            return
    raise TimeoutError(f"vehicles heartbeating {sorted(seen)}, armable {sorted(ready)}")


@atexit.register
def _stop_all() -> None:
    for handle in list(_LIVE):
        handle.stop()
