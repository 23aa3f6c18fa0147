"""Telemetry logs: every MAVLink packet to and from a vehicle, as MAVProxy and QGC write them.

Format: for each packet, an 8-byte big-endian timestamp (microseconds since the Unix epoch)
followed by the packet's raw bytes. Written and flushed packet by packet, so a crash of the
ground station leaves a readable log (pymavlink's ``mavutil.mavlogfile`` reads it).
"""

from __future__ import annotations

import struct
import threading
import time
from pathlib import Path
from typing import BinaryIO

from gcs.errors import LinkError


class TlogWriter:
    """Appends timestamped packets to one .tlog file; safe to call from several threads."""

    def __init__(self, path: Path, *, append: bool = False) -> None:
        self.path = path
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
            self._fh.write(struct.pack(">Q", t_us) + packet)
            self._fh.flush()
            self.packets += 1

    def close(self) -> None:
        """Flush and close; later writes are ignored."""
        with self._lock:
            if not self._fh.closed:
                self._fh.close()
