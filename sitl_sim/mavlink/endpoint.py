"""One vehicle's MAVLink 2 endpoint: a UDP socket, a pymavlink encoder/decoder, a packet hook.

PX4 SITL layout: vehicle i (system id i + 1, component 1) listens on 127.0.0.1:14580 + i and
sends to 127.0.0.1:14540 + i (API / offboard link) and to 127.0.0.1:14550 (ground station
link); every address that sends the vehicle a valid packet (a known message with a good CRC;
with signing on, also correctly signed) also receives its stream while it keeps talking (PX4
answers the address a packet came from), so ``udpout`` clients work too. Garbage, unknown
message ids and, with signing, unsigned senders get no stream.

Hook points for later layers:
- ``packet_filter`` (``PacketFilter``) sees every raw datagram in both directions and returns
  what to deliver and after which delay: link loss, duplication and delay (hence reordering)
  wrap here without touching the vehicle.
- ``mav`` is the pymavlink ``MAVLink`` object that encodes and decodes every packet: MAVLink
  signing is configured on it (``mav.signing``) and then applies to both directions.
- ``tlog_path`` writes every datagram, sent and received, as a ``.tlog`` (8-byte big-endian
  wall-clock microseconds, then the packet).
"""

from __future__ import annotations

import contextlib
import heapq
import socket
import struct
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, BinaryIO, Protocol

from pymavlink.dialects.v20 import common as mavlink2

from sitl_sim.errors import ConfigError
from sitl_sim.mavlink.log_guard import write_log

Address = tuple[str, int]
MAX_DATAGRAM = 65535
PEER_TIMEOUT_S = 5.0
"""A peer that has not sent anything for this long stops receiving the stream, s."""


class PacketFilter(Protocol):
    """Link-impairment hook: each datagram becomes zero or more (delay_s, datagram) pairs."""

    def outgoing(self, data: bytes) -> Sequence[tuple[float, bytes]]:
        """Datagrams to send for one sent by the vehicle (empty drops it)."""
        ...

    def incoming(self, data: bytes) -> Sequence[tuple[float, bytes]]:
        """Datagrams to deliver to the vehicle for one received (empty drops it)."""
        ...


class MavEndpoint:
    """UDP socket plus pymavlink codec for one vehicle (system id ``sysid``, component 1)."""

    def __init__(
        self,
        sysid: int,
        listen: Address,
        destinations: Sequence[Address],
        packet_filter: PacketFilter | None = None,
        tlog_path: Path | None = None,
        compid: int = 1,
    ) -> None:
        self.sysid = sysid
        self.compid = compid
        self.listen = listen
        self.destinations = list(destinations)
        self.packet_filter = packet_filter
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        try:
            self.sock.bind(listen)
        except OSError as exc:
            self.sock.close()
            raise ConfigError(
                f"cannot listen on {listen[0]}:{listen[1]}: {exc.strerror} "
                "(another simulator or PX4 SITL there? use --port-offset)"
            ) from None
        self.sock.setblocking(False)
        self.mav: Any = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.peers: dict[Address, float] = {}
        self.last_source: Address | None = None
        self.bad_packets = 0
        self.sent_packets = 0
        self._delayed: list[tuple[float, int, bool, bytes, Address | None]] = []
        self._delay_seq = 0
        self._tlog: BinaryIO | None = tlog_path.open("ab") if tlog_path is not None else None

    def fileno(self) -> int:
        """The socket's file descriptor (for select)."""
        return self.sock.fileno()

    def close(self) -> None:
        """Close the socket and the tlog."""
        self.sock.close()
        if self._tlog is not None:
            with contextlib.suppress(OSError):  # a full disk: its last packets are lost
                self._tlog.close()
            self._tlog = None

    # -- sending ---------------------------------------------------------------------------
    def send(self, msg: Any) -> None:
        """Encode a pymavlink message once and send it to every destination and live peer."""
        data = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.send_bytes(data)

    def send_bytes(self, data: bytes) -> None:
        """Send an encoded packet, through the packet filter when one is set."""
        if self.packet_filter is None:
            self._transmit(data)
            return
        for delay_s, out in self.packet_filter.outgoing(data):
            self._schedule(delay_s, False, out)

    def _transmit(self, data: bytes) -> None:
        self.sent_packets += 1
        self._log(data)
        for addr in self.destinations:
            self._sendto(data, addr)
        for addr in self.peers:
            self._sendto(data, addr)

    def _sendto(self, data: bytes, addr: Address) -> None:
        with contextlib.suppress(OSError):  # nobody listening / buffer full: the packet is lost
            self.sock.sendto(data, addr)

    # -- receiving -------------------------------------------------------------------------
    def receive(self) -> list[Any]:
        """Drain the socket and return the decoded messages (bad packets are counted)."""
        messages: list[Any] = []
        now = time.monotonic()
        while True:
            try:
                data, addr = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            if self.packet_filter is None:
                messages.extend(self._decode(data, addr, now))
            else:
                for delay_s, got in self.packet_filter.incoming(data):
                    self._schedule(delay_s, True, got, addr)
        messages.extend(self._release_due(now))
        return messages

    def _note_peer(self, addr: Address, now: float) -> None:
        self.last_source = addr
        if addr not in self.destinations:
            self.peers[addr] = now
        if len(self.peers) > 0 and int(now) % 5 == 0:
            for peer, seen in list(self.peers.items()):
                if now - seen > PEER_TIMEOUT_S:
                    del self.peers[peer]

    def _decode(self, data: bytes, addr: Address, now: float) -> list[Any]:
        """The messages of one datagram; its sender becomes a stream peer only if one is a
        known, CRC-checked message (with signing: correctly signed), so garbage or unsigned
        senders get no stream."""
        self._log(data)
        try:
            parsed = self.mav.parse_buffer(data)
        except Exception:  # pymavlink raises on some malformed input even when robust
            self.bad_packets += 1
            return []
        out: list[Any] = []
        for msg in parsed or ():
            if msg.get_type() == "BAD_DATA":
                self.bad_packets += 1
            else:
                out.append(msg)
        if any(not m.get_type().startswith("UNKNOWN") for m in out):  # unknown ids: no CRC
            self._note_peer(addr, now)
        return out

    # -- delayed delivery (packet filter) --------------------------------------------------
    def _schedule(
        self, delay_s: float, inbound: bool, data: bytes, source: Address | None = None
    ) -> None:
        if delay_s <= 0.0 and not inbound:
            self._transmit(data)
            return
        self._delay_seq += 1
        due = time.monotonic() + delay_s
        heapq.heappush(self._delayed, (due, self._delay_seq, inbound, data, source))

    def _release_due(self, now: float) -> list[Any]:
        out: list[Any] = []
        while self._delayed and self._delayed[0][0] <= now:
            _, _, inbound, data, source = heapq.heappop(self._delayed)
            if not inbound:
                self._transmit(data)
            elif source is not None:
                out.extend(self._decode(data, source, now))
        return out

    def _log(self, data: bytes) -> None:
        if self._tlog is None:
            return
        stamped = struct.pack(">Q", int(time.time() * 1e6)) + data
        if not write_log(self._tlog, stamped, flush=False):
            self._tlog = None  # a full disk: the vehicle flies on without its tlog
