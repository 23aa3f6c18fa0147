"""The raw MAVLink a :class:`sitl_sim.Fleet` speaks itself: waiting for the vehicles'
heartbeats on the ground-station port, and MAV_CMD_INJECT_FAILURE over a side channel."""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from sitl_sim.errors import SimError

HOST = "127.0.0.1"
PREARM_CHECK: int = mavlink2.MAV_SYS_STATUS_PREARM_CHECK
"""Set in SYS_STATUS health once the vehicle is armable."""
MAV_CMD_INJECT_FAILURE: int = mavlink2.MAV_CMD_INJECT_FAILURE
FLEET_SYSID = 254
"""System id of the fleet's side channel (MAVSDK uses 245, QGroundControl 255)."""
MAV_RESULT_ACCEPTED: int = mavlink2.MAV_RESULT_ACCEPTED
MAV_RESULT_DENIED: int = mavlink2.MAV_RESULT_DENIED
MAV_RESULT_UNSUPPORTED: int = mavlink2.MAV_RESULT_UNSUPPORTED


def _names(enum: str, prefixes: tuple[str, ...]) -> dict[str, int]:
    """pymavlink's entries of ``enum`` by their short lower-case name (prefix cut)."""
    names = {}
    for value, entry in mavlink2.enums[enum].items():
        if entry.name.endswith("_ENUM_END"):
            continue
        short = next(entry.name[len(p) :] for p in prefixes if entry.name.startswith(p))
        names[short.lower()] = int(value)
    return names


FAILURE_UNITS = {
    **_names("FAILURE_UNIT", ("FAILURE_UNIT_SENSOR_", "FAILURE_UNIT_SYSTEM_")),
    "link_lost": mavlink2.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL,
}
"""MAVLink FAILURE_UNIT by name ("gps", "motor", ...; "link_lost" = SYSTEM_MAVLINK_SIGNAL:
it stops sending)."""
FAILURE_TYPES = _names("FAILURE_TYPE", ("FAILURE_TYPE_",))
"""MAVLink FAILURE_TYPE by name ("ok" clears a failure)."""


class InjectionRefused(SimError):
    """A vehicle refused MAV_CMD_INJECT_FAILURE: ``result`` is the MAV_RESULT it answered."""

    def __init__(self, sysid: int, failure: str | int, result: int) -> None:
        super().__init__(self.describe(sysid, failure, result))
        self.sysid = sysid
        self.failure = failure
        self.result = result
        """The COMMAND_ACK's MAV_RESULT (DENIED: SYS_FAILURE_EN = 0; UNSUPPORTED...)."""

    @staticmethod
    def describe(sysid: int, failure: str | int, result: int) -> str:
        """The message of this refusal."""
        hint = " (SYS_FAILURE_EN = 0: allow_failure_injection=False?)"
        why = hint if result == MAV_RESULT_DENIED else ""
        return f"vehicle {sysid} refused failure {failure!r}: MAV_RESULT {result}{why}"


class FailureInjectionUnavailable(InjectionRefused):
    """The simulator does not support MAV_CMD_INJECT_FAILURE (or this failure):
    MAV_RESULT_UNSUPPORTED."""

    @staticmethod
    def describe(sysid: int, failure: str | int, result: int) -> str:
        """The message of this refusal."""
        return f"vehicle {sysid} does not support failure {failure!r} (MAV_RESULT_UNSUPPORTED)"


def refusal(sysid: int, failure: str | int, result: int) -> InjectionRefused:
    """The error of a refused injection (FailureInjectionUnavailable for UNSUPPORTED)."""
    kind = FailureInjectionUnavailable if result == MAV_RESULT_UNSUPPORTED else InjectionRefused
    return kind(sysid, failure, result)


SIDE_LINK_ID = 7
"""MAVLink 2 signing link id of the side channel (the ground station uses others)."""


def _parser(key: bytes | None = None) -> Any:
    mav = mavlink2.MAVLink(None, srcSystem=FLEET_SYSID, srcComponent=190)
    mav.robust_parsing = True
    if key is not None:
        from sitl_sim.mavlink.signing import signing_timestamp_now

        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = SIDE_LINK_ID
        mav.signing.timestamp = signing_timestamp_now()
    return mav


def wait_heartbeats(
    sock: socket.socket,
    sysids: set[int],
    armable: bool,
    timeout_s: float,
    alive: Callable[[], bool],
) -> None:
    """Read ``sock`` (bound to the ground-station port) until every system id heartbeats
    and, with ``armable``, reports PREARM_CHECK healthy; raises SimError otherwise."""
    mav = _parser()
    seen: set[int] = set()
    ready: set[int] = set()
    deadline = time.monotonic() + timeout_s
    sock.settimeout(0.1)
    while not (seen >= sysids and (not armable or ready >= sysids)):
        if not alive():
            raise SimError("sitl-sim exited while starting")
        if time.monotonic() > deadline:
            raise SimError(
                f"vehicles not ready after {timeout_s:g} s: heartbeating {sorted(seen)}, "
                f"armable {sorted(ready)}, expected {sorted(sysids)}"
            )
        try:
            data = sock.recv(65535)
        except TimeoutError:
            continue
        for msg in mav.parse_buffer(data) or ():
            kind = msg.get_type()
            if kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
                seen.add(msg.get_srcSystem())
            elif kind == "SYS_STATUS" and msg.onboard_control_sensors_health & PREARM_CHECK:
                ready.add(msg.get_srcSystem())


def failure_codes(failure: str | int, failure_type: str | int) -> tuple[int, int]:
    """(FAILURE_UNIT, FAILURE_TYPE) from names or numbers."""
    unit = FAILURE_UNITS.get(failure) if isinstance(failure, str) else failure
    kind = FAILURE_TYPES.get(failure_type) if isinstance(failure_type, str) else failure_type
    if unit is None:
        raise SimError(f"unknown failure {failure!r} (one of {', '.join(FAILURE_UNITS)})")
    if kind is None:
        raise SimError(f"unknown failure type {failure_type!r} (one of {', '.join(FAILURE_TYPES)})")
    return unit, kind


def inject_failure(
    port: int,
    sysid: int,
    codes: tuple[int, int, int],
    timeout_s: float,
    key: bytes | None = None,
) -> int | None:
    """Send MAV_CMD_INJECT_FAILURE (unit, type, instance) to the vehicle listening on
    ``port``, signed with ``key`` if given (three tries, like MAVSDK); returns the
    COMMAND_ACK result, or None if no answer came."""
    unit, kind, instance = codes
    mav = _parser(key)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind((HOST, 0))
        sock.settimeout(0.05)
        for confirmation in range(3):
            msg = mav.command_long_encode(
                sysid, 1, MAV_CMD_INJECT_FAILURE, confirmation, unit, kind, instance, 0, 0, 0, 0
            )
            sock.sendto(msg.pack(mav), (HOST, port))
            mav.seq = (mav.seq + 1) % 256
            deadline = time.monotonic() + timeout_s / 3
            while time.monotonic() < deadline:
                try:
                    data = sock.recv(65535)
                except TimeoutError:
                    continue
                for got in mav.parse_buffer(data) or ():
                    if (
                        got.get_type() == "COMMAND_ACK"
                        and got.command == MAV_CMD_INJECT_FAILURE
                        and got.get_srcSystem() == sysid
                    ):
                        return int(got.result)
    return None
