"""Telemetry logs: every MAVLink packet to and from a vehicle, as MAVProxy and QGC write them.

"From": every packet the link accepted from the vehicle. A packet the link dropped (not
correctly signed with a key, or from another address than the vehicle's: see
:mod:`gcs.link.connection`) is never written, so what reads a .tlog back (the report's
tracks, :func:`read_track`) sees only the vehicle's own packets.

Format: for each packet, an 8-byte big-endian timestamp (microseconds since the Unix epoch)
followed by the packet's raw bytes. Written and flushed packet by packet, so a crash of the
ground station leaves a readable log (pymavlink's ``mavutil.mavlogfile`` reads it).

A write error (a full disk) never reaches the caller, which may be a receive thread: the
writer keeps the error (:attr:`TlogWriter.error`), tells ``on_error`` once, and writes no
more to that file.
"""

from __future__ import annotations

import contextlib
import struct
import threading
import time
from collections.abc import Callable, Collection, Iterator
from pathlib import Path
from typing import Any, BinaryIO

from gcs.errors import LinkError
from gcs.frames import GeoOrigin, from_degE7
from gcs.track import TrackSample

WriteErrorHook = Callable[[Path, OSError], object]


class TlogWriter:
    """Appends timestamped packets to one .tlog file; safe to call from several threads."""

    def __init__(
        self, path: Path, *, append: bool = False, on_error: WriteErrorHook | None = None
    ) -> None:
        """``on_error``: told once of the first write error (then the file is closed)."""
        self.path = path
        self.error: OSError | None = None
        """The write error that stopped this log (None: every write so far succeeded)."""
        self._on_error = on_error
        try:
            self._fh: BinaryIO = path.open("ab" if append else "xb")
        except FileExistsError:
            raise LinkError(f"{path}: telemetry log already exists, not overwriting") from None
        except OSError as exc:
            raise LinkError(f"{path}: cannot write telemetry log: {exc.strerror}") from None
        self._lock = threading.Lock()
        self.packets = 0

    def write(self, packet: bytes, t_unix_s: float | None = None) -> None:
        """Write one packet with its timestamp (now, unless given) and flush."""
        t_us = int((time.time() if t_unix_s is None else t_unix_s) * 1e6)
        with self._lock:
            if self._fh.closed:
                return
            try:
                self._fh.write(struct.pack(">Q", t_us) + packet)
                self._fh.flush()
            except OSError as exc:
                self.error = exc
                with contextlib.suppress(OSError):  # closing flushes the buffer again
                    self._fh.close()
                if self._on_error is not None:
                    self._on_error(self.path, exc)
                return
            self.packets += 1

    def close(self) -> None:
        """Flush and close; later writes are ignored."""
        with self._lock:
            if not self._fh.closed:
                with contextlib.suppress(OSError):  # a full disk was told at the write
                    self._fh.close()


_V1, _V2 = 0xFE, 0xFD
_SIGNED = 0x01  # MAVLINK_IFLAG_SIGNED: a 13-byte signature follows the checksum


def iter_tlog(path: Path, msg_ids: Collection[int] | None) -> Iterator[tuple[float, Any]]:
    """(Unix time, decoded message) of every packet of a .tlog whose message id is one of
    ``msg_ids`` (None: every packet), in order; the other packets are skipped by their
    framing alone, never decoded (a flight's log is mostly heartbeats and attitudes). A
    record cut off at the end (a crash, or a log still being written) or a byte that starts
    no packet ends the read; a packet that does not decode (a damaged file) is skipped."""
    from pymavlink.dialects.v20 import common

    data = path.read_bytes()
    mav = common.MAVLink(None)
    wanted = None if msg_ids is None else frozenset(msg_ids)
    pos, end = 0, len(data)
    while pos + 9 <= end:
        t_us = int.from_bytes(data[pos : pos + 8], "big")
        start = pos + 8
        stx = data[start]
        if stx == _V2:
            if start + 10 > end:
                break
            size = 12 + data[start + 1] + (13 if data[start + 2] & _SIGNED else 0)
            msg_id = int.from_bytes(data[start + 7 : start + 10], "little")
        elif stx == _V1:
            if start + 6 > end:
                break
            size, msg_id = 8 + data[start + 1], data[start + 5]
        else:
            break
        pos = start + size
        if pos > end:
            break
        if wanted is None or msg_id in wanted:
            try:
                msg = mav.decode(bytearray(data[start:pos]))
            except common.MAVError:
                continue
            yield t_us / 1e6, msg


def read_track(path: Path, geo: GeoOrigin) -> list[TrackSample]:
    """Every GLOBAL_POSITION_INT a .tlog recorded, as track samples on this process's
    monotonic clock (from the tlog's Unix timestamps): a resumed flight's whole track."""
    from pymavlink.dialects.v20 import common

    if not path.is_file():
        return []
    offset_s = time.time() - time.monotonic()
    out: list[TrackSample] = []
    seq = -1
    position, current = (
        common.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
        common.MAVLINK_MSG_ID_MISSION_CURRENT,
    )
    for t_unix_s, msg in iter_tlog(path, (position, current)):
        if msg.get_srcComponent() != 1:
            continue
        if msg.get_msgId() == current:
            seq = int(msg.seq)
            continue
        p = geo.global_to_world(from_degE7(msg.lat), from_degE7(msg.lon), msg.alt / 1000.0)
        out.append(
            TrackSample(
                t_unix_s - offset_s,
                msg.time_boot_ms / 1000.0,
                (float(p[0]), float(p[1]), float(p[2])),
                seq,
            )
        )
    return out
