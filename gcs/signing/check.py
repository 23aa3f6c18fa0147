"""MAVLink 2 signature checks on received packets (pure: hashlib, no pymavlink).

Both ends use it: the ground station's link (``gcs.link``) and the simulated vehicles
(``sitl_sim.mavlink.signing``). It replaces pymavlink's own check, which has two flaws: it stores a
stream's timestamp before it verifies the signature (so one packet with a wrong key and a
far-future timestamp locks that stream out without knowing the key), and it accepts any
timestamp ahead of the receiver's clock (so one correctly signed packet stamped a year ahead
makes every later packet at the right time look replayed: the fleet is locked out).

Here a packet is accepted only if it is MAVLink 2, signed, its signature verifies with the
key, its timestamp is at most ``MAX_FUTURE_S`` ahead of this machine's clock, and it is newer
than the last accepted one of its stream ``(link id, system, component)`` (a new stream may
be at most ``MAX_NEW_STREAM_AGE_S`` behind, as pymavlink and the MAVLink signing spec
allow). Only accepted packets advance the stored timestamps.
"""

from __future__ import annotations

import hashlib
import hmac
import time
from collections.abc import Callable

SIGNING_EPOCH_UNIX_S = 1_420_070_400
"""2015-01-01T00:00:00Z: MAVLink signing timestamps count 10 us units from here."""
UNITS_PER_S = 100_000
MAX_FUTURE_S = 60.0
"""A signed timestamp more than this far ahead of the receiver's clock is refused, s."""
MAX_NEW_STREAM_AGE_S = 60.0
"""A new stream's first timestamp may be at most this far behind the receiver's, s."""

STX_V1 = 0xFE
STX_V2 = 0xFD
IFLAG_SIGNED = 0x01
HEADER_V2_LEN = 10
CRC_LEN = 2
SIGNATURE_BLOCK_LEN = 13

UNSIGNED = "unsigned"
MAVLINK1 = "MAVLink 1"
BAD_SIGNATURE = "bad signature"
REPLAYED = "replayed"
STALE = "stale timestamp"
FUTURE = "future timestamp"
REASONS = (UNSIGNED, MAVLINK1, BAD_SIGNATURE, REPLAYED, STALE, FUTURE)
"""Why a packet is refused, in the words counters and warnings use."""

StreamKey = tuple[int, int, int]


def signing_timestamp(t_unix_s: float | None = None) -> int:
    """The signing timestamp of a wall-clock time (now unless given)."""
    t = time.time() if t_unix_s is None else t_unix_s
    return max(0, int((t - SIGNING_EPOCH_UNIX_S) * UNITS_PER_S))


def packet_timestamp(packet: bytes) -> int:
    """The signature timestamp of a signed MAVLink 2 packet."""
    return int.from_bytes(packet[-12:-6], "little")


def signature_of(secret: bytes, signed_part: bytes) -> bytes:
    """The 6-byte MAVLink 2 signature: SHA-256 of key + everything before the signature."""
    return hashlib.sha256(secret + signed_part).digest()[:6]


class SignatureChecker:
    """Accepts only correctly signed, fresh MAVLink 2 packets; remembers each stream.

    Not thread-safe: call from one receive thread (or under a lock)."""

    def __init__(
        self,
        secret: bytes,
        *,
        max_future_s: float = MAX_FUTURE_S,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self._secret = secret
        self._max_future = int(max_future_s * UNITS_PER_S)
        self._max_age = int(MAX_NEW_STREAM_AGE_S * UNITS_PER_S)
        self._clock = clock
        self.streams: dict[StreamKey, int] = {}
        """Last accepted timestamp of every stream (link id, system id, component id)."""
        self.newest = 0
        """The newest accepted timestamp (never more than max_future_s ahead of the clock)."""

    def check(self, packet: bytes, local_timestamp: int = 0, *, record: bool = True) -> str | None:
        """None if the packet is accepted (its stream's timestamp is then stored, unless
        ``record`` is False), else the reason (one of ``REASONS``). ``local_timestamp``: the
        receiver's own signing timestamp, which a new stream may not be far behind."""
        if not packet or packet[0] == STX_V1:
            return MAVLINK1 if packet else UNSIGNED
        if (
            packet[0] != STX_V2
            or len(packet) < HEADER_V2_LEN + CRC_LEN + SIGNATURE_BLOCK_LEN
            or not packet[2] & IFLAG_SIGNED
        ):
            return UNSIGNED
        if not hmac.compare_digest(signature_of(self._secret, packet[:-6]), packet[-6:]):
            return BAD_SIGNATURE
        stamp = packet_timestamp(packet)
        now = signing_timestamp(self._clock())
        if stamp > now + self._max_future:
            return FUTURE
        key = (packet[-13], packet[5], packet[6])
        last = self.streams.get(key)
        if last is not None and stamp <= last:
            return REPLAYED
        if last is None and stamp + self._max_age < max(now, local_timestamp, self.newest):
            return STALE
        if record:
            self.streams[key] = stamp
            self.newest = max(self.newest, stamp)
        return None
