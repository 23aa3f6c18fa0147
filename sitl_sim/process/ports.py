"""Free UDP port blocks for simulated fleets: PX4 SITL's layout shifted by an offset K.

A fleet of N vehicles with offset K uses, like ``sitl-sim --port-offset K``: vehicle i
listens on 14580 + K + i and sends to 14540 + K + i (its API link) and to 14550 + K (the
ground-station link). ``reserve_block`` finds a K whose ports are all free and keeps it:

- K = 0 is PX4 SITL's own block and is never chosen unless asked for (``offset=0``);
- candidates are multiples of ``BLOCK_STEP``; a fleet whose ports span more than one step
  takes several consecutive steps;
- every step of a candidate is locked with ``fcntl.flock`` on ``<tmp>/sitl_sim-ports/<K>.lock``
  (held until :meth:`PortBlock.release`, or until every process holding the file descriptor
  exits: the simulator inherits it), so fleets in other processes (pytest-xdist workers, other
  test runs) never pick the same block;
- every port of the block is then probed by binding it on 127.0.0.1, so a block that anything
  else uses (a real PX4 SITL, a client bound to 0.0.0.0) is skipped.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import socket
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from sitl_sim.errors import SimError

HOST = "127.0.0.1"
BASE_API_PORT = 14540
"""Vehicle i sends its API (offboard) link to 14540 + K + i (PX4 SITL)."""
GCS_PORT = 14550
"""Every vehicle also sends to the ground-station port 14550 + K (PX4 SITL)."""
BASE_LISTEN_PORT = 14580
"""Vehicle i listens on 14580 + K + i (PX4 SITL)."""
BLOCK_STEP = 100
"""Offsets are multiples of this many ports."""
FIRST_OFFSET = 100
"""Where the search starts by default (K = 0 is left to a real PX4 SITL)."""
MAX_PORT = 65535


class PortsUnavailable(SimError):
    """No free port block (or the one asked for is taken)."""


def lock_dir() -> Path:
    """Folder of the per-block lock files (shared by every user of this machine's /tmp)."""
    path = Path(tempfile.gettempdir()) / "sitl_sim-ports"
    path.mkdir(mode=0o777, parents=True, exist_ok=True)
    return path


def block_ports(offset: int, n_vehicles: int) -> list[int]:
    """Every UDP port a fleet of ``n_vehicles`` with offset ``offset`` uses."""
    api = [BASE_API_PORT + offset + i for i in range(n_vehicles)]
    listen = [BASE_LISTEN_PORT + offset + i for i in range(n_vehicles)]
    return sorted({*api, GCS_PORT + offset, *listen})


def steps_needed(n_vehicles: int) -> int:
    """How many consecutive BLOCK_STEP offsets a fleet's ports span."""
    span = max(block_ports(0, n_vehicles)) - BASE_API_PORT + 1
    return -(-span // BLOCK_STEP)


def udp_port_free(port: int, host: str = HOST) -> bool:
    """True if a UDP socket can bind host:port right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            sock.bind((host, port))
        except OSError:
            return False
    return True


@dataclass(eq=False)
class PortBlock:
    """A reserved offset K and the locks that keep it."""

    offset: int
    n_vehicles: int
    lock_fds: list[int] = field(default_factory=list)

    def api_port(self, i: int) -> int:
        """Port vehicle i sends its API link to (a client listens there: udpin)."""
        return BASE_API_PORT + self.offset + i

    def listen_port(self, i: int) -> int:
        """Port vehicle i listens on."""
        return BASE_LISTEN_PORT + self.offset + i

    @property
    def gcs_port(self) -> int:
        """Ground-station port every vehicle sends to."""
        return GCS_PORT + self.offset

    def ports(self) -> list[int]:
        """Every port of the block."""
        return block_ports(self.offset, self.n_vehicles)

    @property
    def held(self) -> bool:
        """True while this process holds the block's locks."""
        return bool(self.lock_fds)

    def release(self) -> None:
        """Unlock the block (idempotent)."""
        fds, self.lock_fds = self.lock_fds, []
        for fd in fds:
            with contextlib.suppress(OSError):
                os.close(fd)


def lock_path(step_offset: int) -> Path:
    """The lock file of the BLOCK_STEP-aligned offset ``step_offset``."""
    return lock_dir() / f"{step_offset}.lock"


def lock_steps(offset: int, n_vehicles: int) -> list[int]:
    """The BLOCK_STEP-aligned offsets whose locks keep the block at ``offset``."""
    first = offset - offset % BLOCK_STEP
    return [first + k * BLOCK_STEP for k in range(steps_needed(n_vehicles) + (offset != first))]


def holds_lock(pid: int, path: Path) -> bool:
    """True if process ``pid`` holds the flock of ``path`` itself: one of its file
    descriptors is that file and carries the lock (``/proc/PID/fdinfo``: "lock:"). A process
    that merely opened the file does not pass, nor one whose descriptors cannot be read."""
    want = str(path)
    try:
        fds = os.listdir(f"/proc/{pid}/fd")
    except OSError:
        return False
    for fd in fds:
        try:
            if os.readlink(f"/proc/{pid}/fd/{fd}") != want:
                continue
            info = Path(f"/proc/{pid}/fdinfo/{fd}").read_text()
        except OSError:
            continue
        if any(line.startswith("lock:") and "FLOCK" in line for line in info.splitlines()):
            return True
    return False


def unheld_lock(pid: int, offset: int, n_vehicles: int) -> Path | None:
    """The first lock file of the block at ``offset`` that process ``pid`` does not hold
    (None: it holds the whole block, as a simulator given the block's locks does)."""
    for step in lock_steps(offset, n_vehicles):
        if not holds_lock(pid, lock_path(step)):
            return lock_path(step)
    return None


def _lock(offset: int) -> int | None:
    path = lock_path(offset)
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
    except OSError:  # another user's lock file: that block is theirs
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


def sim_ports(offset: int, n_vehicles: int) -> list[int]:
    """The ports a simulator and its Fleet bind themselves: every vehicle's listening port
    and the ground-station port (the API ports are bound by clients)."""
    listen = [BASE_LISTEN_PORT + offset + i for i in range(n_vehicles)]
    return sorted({GCS_PORT + offset, *listen})


def try_block(offset: int, n_vehicles: int, probe_api: bool = True) -> PortBlock | None:
    """Lock and probe the block at ``offset``; None if it is taken. ``probe_api=False``
    leaves the API ports 14540 + K + i unprobed (the caller's clients may listen there)."""
    if n_vehicles < 1 or offset < 0 or BASE_API_PORT + offset < 1024:
        raise PortsUnavailable(f"no port block for {n_vehicles} vehicles at offset {offset}")
    if max(block_ports(offset, n_vehicles)) > MAX_PORT:
        return None
    block = PortBlock(offset, n_vehicles)
    for step in lock_steps(offset, n_vehicles):
        fd = _lock(step)
        if fd is None:
            block.release()
            return None
        block.lock_fds.append(fd)
    probed = block.ports() if probe_api else sim_ports(offset, n_vehicles)
    if not all(udp_port_free(p) for p in probed):
        block.release()
        return None
    return block


def reserve_block(
    n_vehicles: int, offset: int | None = None, start: int = FIRST_OFFSET
) -> PortBlock:
    """A free, locked port block for ``n_vehicles``: at ``offset`` if given (raises
    PortsUnavailable if it is locked or a port the simulator binds is taken; the API ports
    are left to the caller's clients), else the first free multiple of BLOCK_STEP from
    ``start`` (never 0 unless ``start`` is 0)."""
    if offset is not None:
        block = try_block(offset, n_vehicles, probe_api=False)
        if block is None:
            raise PortsUnavailable(f"UDP ports of offset {offset} are in use or locked")
        return block
    step = BLOCK_STEP * steps_needed(n_vehicles)
    first = max(0, start) + (-max(0, start)) % BLOCK_STEP
    for k in range(first, MAX_PORT - BASE_API_PORT, step):
        block = try_block(k, n_vehicles)
        if block is not None:
            return block
    raise PortsUnavailable(f"no free UDP port block for {n_vehicles} vehicles")
