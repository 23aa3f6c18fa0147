"""MAVLink 2 message signing on a vehicle (``sitl-sim --signing-key-file FILE``).

The key file is read by ``gcs.signing_key.load_signing_key`` (32 raw bytes, or a passphrase
hashed with SHA-256 as MAVProxy does); a missing, empty or malformed file is an error (exit
2). ``SigningGuard`` configures the vehicle's pymavlink codec as mavutil's ``setup_signing``
does, with ``sign_outgoing=True`` and an ``allow_unsigned_callback`` that refuses everything:
pymavlink then drops every unsigned packet, every bad signature, every replay (a timestamp
not above the last one of its stream ``(link id, system, component)``) and every new stream
more than a minute older than the vehicle's clock. Rejections are counted
(``signing.reject_count``) and reported at most every ``REPORT_PERIOD_S`` wall seconds by a
STATUSTEXT and a run-log line. The outgoing timestamp follows the wall clock (10 us units
since 2015-01-01, never going back), so clients that join later accept the vehicle's stream.
The key itself is never printed or logged.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any

from gcs.signing_key import SigningKey

if TYPE_CHECKING:
    from sitl_sim.vehicle import Vehicle

SIGNING_EPOCH_UNIX_S = 1_420_070_400
"""2015-01-01T00:00:00Z, the origin of MAVLink signing timestamps."""
REPORT_PERIOD_S = 5.0
"""At most one report of rejected messages per this many seconds (wall)."""
SEV_WARNING = 4
VEHICLE_LINK_ID = 0


def signing_timestamp_now() -> int:
    """The current signing timestamp: 10 us units since 2015-01-01."""
    return max(0, int((time.time() - SIGNING_EPOCH_UNIX_S) * 100_000))


def _refuse_unsigned(mav: Any, msg_id: int) -> bool:
    return False


class SigningGuard:
    """Signs what a vehicle sends, rejects what is not correctly signed, reports rejections."""

    def __init__(self, vehicle: Vehicle, key: SigningKey) -> None:
        self.vehicle = vehicle
        signing = vehicle.mav.signing
        signing.secret_key = key.secret
        signing.sign_outgoing = True
        signing.link_id = VEHICLE_LINK_ID
        signing.timestamp = signing_timestamp_now()
        signing.allow_unsigned_callback = _refuse_unsigned
        self.reported = 0
        self._report_wall = -math.inf
        vehicle.record("signing", enabled=True, key_kind=key.kind)

    @property
    def rejected(self) -> int:
        """Messages rejected so far (unsigned, bad signature, replayed or stale)."""
        return int(self.vehicle.mav.signing.reject_count)

    def poll(self, wall: float) -> None:
        """Keep the outgoing timestamp on the wall clock; report new rejections (rate-limited)."""
        signing = self.vehicle.mav.signing
        signing.timestamp = max(int(signing.timestamp), signing_timestamp_now())
        total = self.rejected
        if total > self.reported and wall - self._report_wall >= REPORT_PERIOD_S:
            new = total - self.reported
            self.reported, self._report_wall = total, wall
            self.vehicle.statustext(SEV_WARNING, f"Signing: rejected {new} msgs ({total} total)")
            self.vehicle.record("signing_rejected", new=new, total=total)
