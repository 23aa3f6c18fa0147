"""MAVLink 2 message signing on a vehicle (``sitl-sim --signing-key-file FILE``).

The key file is read by ``gcs.signing.key.load_signing_key`` (32 raw bytes, or a passphrase
hashed with SHA-256 as MAVProxy does); a missing, empty or malformed file is an error (exit
2). ``SigningGuard`` configures the vehicle's pymavlink codec as mavutil's ``setup_signing``
does, with ``sign_outgoing=True`` and an ``allow_unsigned_callback`` that refuses everything,
so pymavlink drops every unsigned and MAVLink 1 packet. Signed packets are checked by
:class:`gcs.signing.check.SignatureChecker` in place of pymavlink's own check: it drops a bad
signature, a replay (a timestamp not above the last one of its stream ``(link id, system,
component)``), a new stream more than a minute older than the vehicle's clock, and a
timestamp more than ``MAX_FUTURE_S`` ahead of it; only an accepted packet advances the stored
timestamps (pymavlink stores a stream's timestamp before checking the signature, and takes any
future one, so one packet stamped a year ahead locked the ground station out). Rejections are
counted (``signing.reject_count``, and by reason in ``reasons``) and reported at most every
``REPORT_PERIOD_S`` wall seconds by a STATUSTEXT and a run-log line. The outgoing timestamp
follows the wall clock (10 us units since 2015-01-01, never going back), so clients that join
later accept the vehicle's stream. The key itself is never printed or logged.
"""

from __future__ import annotations

import math
from collections import Counter
from typing import Any

from gcs.signing.check import MAX_FUTURE_S, SIGNING_EPOCH_UNIX_S, SignatureChecker
from gcs.signing.check import signing_timestamp as signing_timestamp_now
from gcs.signing.key import SigningKey
from sitl_sim.autopilot.codes import SEV_WARNING
from sitl_sim.mavlink.views import Outbox

__all__ = ["MAX_FUTURE_S", "SIGNING_EPOCH_UNIX_S", "SigningGuard", "signing_timestamp_now"]
REPORT_PERIOD_S = 5.0
"""At most one report of rejected messages per this many seconds (wall)."""
VEHICLE_LINK_ID = 0


def _refuse_unsigned(mav: Any, msg_id: int) -> bool:
    return False


class SigningGuard:
    """Signs what a vehicle sends, rejects what is not correctly signed, reports rejections."""

    def __init__(self, vehicle: Outbox, key: SigningKey) -> None:
        self.vehicle = vehicle
        signing = vehicle.mav.signing
        signing.secret_key = key.secret
        signing.sign_outgoing = True
        signing.link_id = VEHICLE_LINK_ID
        signing.timestamp = signing_timestamp_now()
        signing.allow_unsigned_callback = _refuse_unsigned
        self._checker = SignatureChecker(key.secret)
        self.reasons: Counter[str] = Counter()
        """Signed packets rejected, by reason (:data:`gcs.signing.check.REASONS`)."""
        vehicle.mav.check_signature = self._check_signature  # replaces pymavlink's check
        self.reported = 0
        self._report_wall = -math.inf
        vehicle.record("signing", enabled=True, key_kind=key.kind)

    def _check_signature(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        """pymavlink's ``check_signature`` hook: True if the signed packet is accepted."""
        signing = self.vehicle.mav.signing
        reason = self._checker.check(bytes(msgbuf), int(signing.timestamp))
        if reason is not None:
            self.reasons[reason] += 1
            return False
        signing.timestamp = max(int(signing.timestamp), self._checker.newest)
        return True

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
            reasons = dict(self.reasons)
            self.vehicle.record("signing_rejected", new=new, total=total, reasons=reasons)
