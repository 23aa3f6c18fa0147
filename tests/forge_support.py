"""Forged MAVLink for the trust tests: what an attacker on this host sends the ground station
(a HEARTBEAT saying MAV_STATE_EMERGENCY, a GLOBAL_POSITION_INT far away, a STATUSTEXT),
unsigned, MAVLink 1, signed with a wrong key, or signed with the right key at a chosen time;
and a relay whose socket is the vehicle's address for the ground station, through which a
test injects packets as an attacker on the vehicle's path (or one spoofing its address)."""

from __future__ import annotations

import time
from typing import Any

from lossy_relay import LossyRelay
from pymavlink import mavutil
from pymavlink.dialects.v10 import common as mavlink1
from pymavlink.dialects.v20 import common as mavlink2

from gcs.frames import GeoOrigin, degE7
from gcs.signing.check import signing_timestamp

MAV = mavutil.mavlink
FORGED_TEXT = "FORGED: motor failure"
FORGED_NORTH_M = 200.0
"""The forged position is this far north of the world origin."""
YEAR_S = 365 * 86400.0


def encoder(
    sysid: int,
    compid: int = 1,
    *,
    key: bytes | None = None,
    t_unix_s: float | None = None,
    link_id: int = 0,
) -> Any:
    """A MAVLink 2 encoder for (sysid, compid); with a key it signs at ``t_unix_s`` (now)."""
    mav: Any = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    if key is not None:
        mav.signing.secret_key, mav.signing.sign_outgoing = key, True
        mav.signing.link_id = link_id
        mav.signing.timestamp = signing_timestamp(time.time() if t_unix_s is None else t_unix_s)
    return mav


def forgeries(mav: Any, geo: GeoOrigin) -> list[bytes]:
    """An emergency HEARTBEAT, a GLOBAL_POSITION_INT FORGED_NORTH_M north of the origin
    and a STATUSTEXT, packed by ``mav``."""
    lat, lon, alt = geo.world_to_global((0.0, FORGED_NORTH_M, 20.0))  # type: ignore[arg-type]
    msgs = [
        mav.heartbeat_encode(
            MAV.MAV_TYPE_QUADROTOR, MAV.MAV_AUTOPILOT_PX4,
            MAV.MAV_MODE_FLAG_SAFETY_ARMED | MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0,
            MAV.MAV_STATE_EMERGENCY,
        ),
        mav.global_position_int_encode(
            10_000_000, degE7(lat), degE7(lon), int(alt * 1000), 20_000, 0, 0, 0, 0
        ),
        mav.statustext_encode(MAV.MAV_SEVERITY_CRITICAL, FORGED_TEXT.encode()),
    ]  # fmt: skip
    out = []
    for msg in msgs:
        out.append(bytes(msg.pack(mav)))
        mav.seq = (mav.seq + 1) % 256
    return out


def mavlink1_heartbeat(sysid: int) -> bytes:
    """An emergency HEARTBEAT from (sysid, 1) in MAVLink 1 (which cannot be signed)."""
    mav: Any = mavlink1.MAVLink(None, srcSystem=sysid, srcComponent=1)
    msg = mav.heartbeat_encode(
        MAV.MAV_TYPE_QUADROTOR, MAV.MAV_AUTOPILOT_PX4, 0, 0, MAV.MAV_STATE_EMERGENCY
    )
    return bytes(msg.pack(mav))


class InjectingRelay(LossyRelay):
    """A lossless relay whose ground-station-side socket is the vehicle's address for the
    ground station; ``inject`` sends from that socket."""

    def inject(self, data: bytes) -> None:
        """Send bytes to the ground station from the vehicle's (relayed) address."""
        self._gcs_side.sendto(data, self._gcs_addr)

    @property
    def source_address(self) -> tuple[str, int]:
        """The address the ground station gets the relayed vehicle's packets from."""
        host, port = self._gcs_side.getsockname()
        return str(host), int(port)
