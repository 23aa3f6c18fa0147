"""A bare pymavlink client on one UDP socket for the fault and signing tests.

It speaks to vehicles by sending to their listen ports (they then stream to it, as PX4
answers a ``udpout`` client) or listens on a bound port; a background thread parses
everything and keeps (arrival wall time, raw datagram, message) in ``received``.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

Predicate = Callable[[Any], bool]


class RawClient:
    """One socket, one parser, one receive thread."""

    def __init__(self, bind_port: int = 0, src_system: int = 250) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.sock.bind(("127.0.0.1", bind_port))
        self.sock.settimeout(0.1)
        self.mav: Any = mavlink2.MAVLink(None, srcSystem=src_system, srcComponent=190)
        self._parser: Any = mavlink2.MAVLink(None)
        self._parser.robust_parsing = True
        self.received: list[tuple[float, bytes, Any]] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65535)
            except (TimeoutError, OSError):
                continue
            now = time.monotonic()
            for msg in self._parser.parse_buffer(data) or ():
                if msg.get_type() != "BAD_DATA":
                    with self._lock:
                        self.received.append((now, data, msg))

    def close(self) -> None:
        """Stop the thread and close the socket."""
        self._stop.set()
        self._thread.join(1.0)
        self.sock.close()

    def send(self, port: int, msg: Any) -> bytes:
        """Pack (with this client's encoder) and send; returns the bytes."""
        data: bytes = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.sock.sendto(data, ("127.0.0.1", port))
        return data

    def send_raw(self, port: int, data: bytes) -> None:
        """Send bytes as they are (a replay)."""
        self.sock.sendto(data, ("127.0.0.1", port))

    def messages(self, since: float = 0.0) -> list[tuple[float, Any]]:
        """(arrival time, message) received at or after ``since``."""
        with self._lock:
            return [(t, m) for t, _, m in self.received if t >= since]

    def wait_for(self, pred: Predicate, timeout_s: float, since: float = 0.0) -> Any | None:
        """The first message since ``since`` matching ``pred``, waiting up to timeout_s."""
        deadline = time.monotonic() + timeout_s
        while True:
            for _, m in self.messages(since):
                if pred(m):
                    return m
            if time.monotonic() > deadline:
                return None
            time.sleep(0.02)

    def command(self, port: int, sysid: int, command: int, *params: float) -> Any:
        """COMMAND_LONG to (sysid, 1); returns the raw bytes sent."""
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        return self.send(port, self.mav.command_long_encode(sysid, 1, command, 0, *p))

    def command_ack(
        self, port: int, sysid: int, command: int, *params: float, timeout_s: float = 2.0
    ) -> int | None:
        """Send a command (three tries) and return the result of its COMMAND_ACK, or None."""
        for _ in range(3):
            since = time.monotonic()
            self.command(port, sysid, command, *params)
            ack = self.wait_for(
                lambda m: (
                    m.get_type() == "COMMAND_ACK"
                    and m.get_srcSystem() == sysid
                    and m.command == command
                ),
                timeout_s / 3,
                since,
            )
            if ack is not None:
                return int(ack.result)
        return None


def from_system(sysid: int, kind: str) -> Predicate:
    """Predicate: a message of type ``kind`` from ``sysid``."""
    return lambda m: m.get_type() == kind and m.get_srcSystem() == sysid
