"""The signature check both ends use (gcs.signing.check) and the link's drop counter
(gcs.link.rejects), in process: each refusal has its reason, only accepted packets advance a
stream's timestamp, a timestamp far ahead is refused (the fleet cannot be locked out), and
drops are reported at a limited rate."""

from __future__ import annotations

import hashlib
from typing import Any

from pymavlink.dialects.v10 import common as mavlink1
from pymavlink.dialects.v20 import common as mavlink2

from gcs.link.rejects import MAX_LINES, OTHER_ADDRESS, RejectLog
from gcs.signing.check import (
    BAD_SIGNATURE,
    FUTURE,
    MAVLINK1,
    REPLAYED,
    STALE,
    UNSIGNED,
    SignatureChecker,
    signing_timestamp,
)

KEY = hashlib.sha256(b"check-test").digest()
WRONG = hashlib.sha256(b"not the key").digest()
NOW_UNIX_S = 1_800_000_000.0
YEAR_S = 365 * 86400.0


def _packet(t_unix_s: float | None = NOW_UNIX_S, key: bytes = KEY, link_id: int = 0) -> bytes:
    """A HEARTBEAT from (1, 1), signed with ``key`` at ``t_unix_s`` (None: unsigned)."""
    mav: Any = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    if t_unix_s is not None:
        mav.signing.secret_key, mav.signing.sign_outgoing = key, True
        mav.signing.link_id, mav.signing.timestamp = link_id, signing_timestamp(t_unix_s)
    return bytes(mav.heartbeat_encode(2, 12, 0, 0, 3).pack(mav))


def _checker() -> SignatureChecker:
    return SignatureChecker(KEY, clock=lambda: NOW_UNIX_S)


def test_a_correctly_signed_fresh_packet_is_accepted_once() -> None:
    check, pkt = _checker(), _packet()
    assert check.check(pkt) is None
    assert check.check(pkt) == REPLAYED
    assert check.check(_packet(NOW_UNIX_S + 0.001)) is None


def test_unsigned_mavlink1_and_wrong_key_are_refused_by_reason() -> None:
    check = _checker()
    v1: Any = mavlink1.MAVLink(None, srcSystem=1, srcComponent=1)
    assert check.check(bytes(v1.heartbeat_encode(2, 12, 0, 0, 3).pack(v1))) == MAVLINK1
    assert check.check(_packet(None)) == UNSIGNED
    assert check.check(_packet(key=WRONG)) == BAD_SIGNATURE
    tampered = bytearray(_packet())
    tampered[12] ^= 0x01  # one payload bit
    assert check.check(bytes(tampered)) == BAD_SIGNATURE
    assert check.check(b"") == UNSIGNED and check.streams == {}


def test_a_new_stream_far_behind_is_stale() -> None:
    check = _checker()
    assert check.check(_packet(NOW_UNIX_S - 120.0)) == STALE
    assert check.check(_packet(NOW_UNIX_S - 30.0)) is None  # a small skew is allowed


def test_a_packet_stamped_a_year_ahead_is_refused_and_locks_nobody_out() -> None:
    check = _checker()
    assert check.check(_packet()) is None
    assert check.check(_packet(NOW_UNIX_S + YEAR_S)) == FUTURE
    assert check.check(_packet(NOW_UNIX_S + 1.0)) is None  # the right time still works
    assert check.check(_packet(NOW_UNIX_S + 50.0)) is None  # a small skew is allowed
    assert check.newest <= signing_timestamp(NOW_UNIX_S + 60.0)


def test_a_wrong_key_cannot_poison_a_stream_timestamp() -> None:
    """pymavlink stores the timestamp before it checks the signature: not here."""
    check = _checker()
    assert check.check(_packet(NOW_UNIX_S + 30.0, key=WRONG)) == BAD_SIGNATURE
    assert check.streams == {}
    assert check.check(_packet()) is None


def test_record_false_checks_without_storing() -> None:
    check = _checker()
    assert check.check(_packet(), record=False) is None
    assert check.streams == {} and check.newest == 0
    assert check.check(_packet()) is None


def test_drops_are_counted_and_reported_at_a_limited_rate() -> None:
    now = [100.0]
    lines: list[str] = []
    log = RejectLog(lines.append, period_s=10.0, clock=lambda: now[0])
    src = ("127.0.0.1", 5555)
    for _ in range(5):
        log.drop(3, OTHER_ADDRESS, src)
    log.drop(3, UNSIGNED, src)
    log.drop(4, OTHER_ADDRESS, src)
    assert len(lines) == 3  # the first of each (vehicle, reason) at once
    assert "system id 3: other address" in lines[0] and "127.0.0.1:5555" in lines[0]
    now[0] += 5.0
    log.flush()
    assert len(lines) == 3  # still within the period
    now[0] += 5.0
    log.flush()
    assert len(lines) == 4 and "dropped 4 packet(s)" in lines[3] and "5 in total" in lines[3]
    log.flush()
    assert len(lines) == 4  # nothing new
    assert log.counts(3) == {OTHER_ADDRESS: 5, UNSIGNED: 1}
    assert log.counts() == {OTHER_ADDRESS: 6, UNSIGNED: 1}
    assert log.by_vehicle() == {3: {OTHER_ADDRESS: 5, UNSIGNED: 1}, 4: {OTHER_ADDRESS: 1}}


def test_a_spray_over_many_system_ids_gives_a_bounded_number_of_lines() -> None:
    now = [0.0]
    lines: list[str] = []
    log = RejectLog(lines.append, period_s=10.0, clock=lambda: now[0])
    for sysid in range(200):
        log.drop(sysid, UNSIGNED, ("127.0.0.1", 5555))
    assert len(lines) == MAX_LINES  # one each for the first ones, the rest deferred
    now[0] += 10.0
    log.flush()
    assert len(lines) == 2 * MAX_LINES
    assert "also dropped 191 packet(s) claiming 191 other" in lines[-1], lines[-1]
    now[0] += 10.0
    log.flush()
    assert len(lines) == 2 * MAX_LINES and sum(log.counts().values()) == 200
