"""COMMAND_LONG / COMMAND_INT handling: every command gets a COMMAND_ACK.

Supported: 400 ARM_DISARM, 22 NAV_TAKEOFF, 21 NAV_LAND, 20 NAV_RETURN_TO_LAUNCH,
176 DO_SET_MODE, 192 DO_REPOSITION, 300 MISSION_START, 224 DO_SET_MISSION_CURRENT,
510 GET_MESSAGE_INTERVAL, 511 SET_MESSAGE_INTERVAL, 512 REQUEST_MESSAGE,
520 REQUEST_AUTOPILOT_CAPABILITIES, 420 INJECT_FAILURE (``sitl_sim.mavlink.failures``).
Everything else is MAV_RESULT_UNSUPPORTED; DENIED / TEMPORARILY_REJECTED where PX4 would
refuse (disarmed take-off, arming while a check fails, an RC-only mode, offboard without a
setpoint stream); a take-off or reposition target outside the geofence (or, without a world,
more than 1000 m above home) is DENIED with a STATUSTEXT (:mod:`sitl_sim.autopilot.fence_guard`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from gcs.frames import from_degE7
from sitl_sim.autopilot.codes import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
)
from sitl_sim.autopilot.mission_items import RELATIVE_FRAMES
from sitl_sim.autopilot.modes import (
    BASE_MODE_CUSTOM_MODE_ENABLED,
    MAIN_AUTO,
    RC_ONLY_MAIN_MODES,
    SUB_AUTO_MISSION,
    mode_from_main_sub,
)
from sitl_sim.mavlink.failures import inject_failure_command
from sitl_sim.mavlink.telemetry import BUILDERS, MSG_AUTOPILOT_VERSION, MSG_HEARTBEAT
from sitl_sim.mavlink.views import CommandTarget

FORCE_MAGIC = 21196
"""param2 of ARM_DISARM that forces the action (PX4)."""

CAPABILITIES: int = (
    mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | mavlink2.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mavlink2.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)
"""What AUTOPILOT_VERSION claims (MAVSDK and QGroundControl check these bits)."""
FLIGHT_SW_VERSION = (1 << 24) | (14 << 16) | (0 << 8) | 255
"""Reported as PX4 v1.14.0 release (major, minor, patch, type 255 = release)."""


@dataclass(frozen=True)
class Command:
    """A COMMAND_LONG or COMMAND_INT, normalised."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    frame: int | None
    """COMMAND_INT's frame (param5/6 are then degE7 integers); None for COMMAND_LONG."""


Handler = Callable[[CommandTarget, Command, float, float], int]


def handle(v: CommandTarget, cmd: Command, t: float, wall: float) -> int:
    """Execute a command and return its MAV_RESULT."""
    handler = _HANDLERS.get(cmd.command)
    if handler is None:
        return MAV_RESULT_UNSUPPORTED
    return handler(v, cmd, t, wall)


def _arm(v: CommandTarget, cmd: Command, t: float, wall: float) -> int:
    p1, p2 = cmd.params[0], cmd.params[1]
    if p1 == 1.0:
        return v.autopilot.arm(t)
    if p1 == 0.0:
        return v.autopilot.disarm(t, force=p2 == FORCE_MAGIC)
    return MAV_RESULT_DENIED


def _takeoff(v: CommandTarget, cmd: Command, t: float, wall: float) -> int:
    alt = cmd.params[6]
    if not math.isfinite(alt) or (cmd.frame is None and alt == 0.0):
        return v.autopilot.takeoff(t, None)
    home_z_m = float(v.autopilot.home_m[2])
    z = v.origin.mavlink_alt_to_world_z(alt, cmd.frame in RELATIVE_FRAMES, home_z_m)
    if abs(z) > 1e4:
        return MAV_RESULT_DENIED
    return v.autopilot.takeoff(t, z)


def _land(v: CommandTarget, cmd: Command, t: float, wall: float) -> int:
    return v.autopilot.land(t)


def _rtl(v: CommandTarget, cmd: Command, t: float, wall: float) -> int:
    return v.autopilot.rtl(t)


def _set_mode(v: CommandTarget, cmd: Command, t: float, wall: float) -> int:
    base, main, sub = cmd.params[0], cmd.params[1], cmd.params[2]
    if not all(math.isfinite(p) for p in (base, main, sub)):
        return MAV_RESULT_DENIED
    if not int(base) & BASE_MODE_CUSTOM_MODE_ENABLED:
        return MAV_RESULT_UNSUPPORTED
    main_i, sub_i = int(main), int(sub)
    if main_i == MAIN_AUTO and sub_i == 0:
        sub_i = SUB_AUTO_MISSION
    mode = mode_from_main_sub(main_i, sub_i)
    if mode is None:
        if main_i in RC_ONLY_MAIN_MODES:
            return MAV_RESULT_TEMPORARILY_REJECTED
        return MAV_RESULT_UNSUPPORTED
    return v.autopilot.set_mode(t, wall, mode)


def _mission_start(v: CommandTarget, cmd: Command, t: float, wall: float) -> int:
    first = cmd.params[0]
    start = int(first) if math.isfinite(first) and 0 <= first < 1e6 else 0
    return v.autopilot.start_mission(t, start)


def _set_current(v: CommandTarget, cmd: Command, t: float, wall: float) -> int:
    seq = cmd.params[0]
    if not math.isfinite(seq) or not v.autopilot.set_current(t, int(seq)):
        return MAV_RESULT_DENIED
    return MAV_RESULT_ACCEPTED


MESSAGE_INTERVAL_MAX_ID = 0xFFFF
"""MESSAGE_INTERVAL's message_id is a uint16, though MAVLink 2 message ids have 24 bits."""


def _msg_id(value: float) -> int | None:
    if not math.isfinite(value) or not 0 <= value < 1 << 24:
        return None
    return int(value)


def _set_interval(v: CommandTarget, cmd: Command, t: float, wall: float) -> int:
    msg_id = _msg_id(cmd.params[0])
    interval = cmd.params[1]
    if msg_id is None or not math.isfinite(interval) or msg_id == MSG_HEARTBEAT:
        return MAV_RESULT_DENIED  # HEARTBEAT stays at 1 Hz: without it clients drop the vehicle
    if not v.scheduler.set_interval(msg_id, interval):
        return MAV_RESULT_UNSUPPORTED
    return MAV_RESULT_ACCEPTED


def _get_interval(v: CommandTarget, cmd: Command, t: float, wall: float) -> int:
    msg_id = _msg_id(cmd.params[0])
    if msg_id is None or msg_id > MESSAGE_INTERVAL_MAX_ID:
        return MAV_RESULT_DENIED  # MESSAGE_INTERVAL cannot name it: no answer to send
    v.send_after_ack(v.mav.message_interval_encode(msg_id, v.scheduler.interval_us(msg_id)))
    return MAV_RESULT_ACCEPTED


def _request_message(v: CommandTarget, cmd: Command, t: float, wall: float) -> int:
    msg_id = _msg_id(cmd.params[0])
    if msg_id == MSG_AUTOPILOT_VERSION:
        send_autopilot_version(v)
        return MAV_RESULT_ACCEPTED
    if msg_id is not None and msg_id in BUILDERS:
        v.send_after_ack(BUILDERS[msg_id](v))
        return MAV_RESULT_ACCEPTED
    return MAV_RESULT_UNSUPPORTED


def _reposition(v: CommandTarget, cmd: Command, t: float, wall: float) -> int:
    lat, lon, alt = cmd.params[4], cmd.params[5], cmd.params[6]
    if cmd.frame is not None:
        lat, lon = from_degE7(int(lat)), from_degE7(int(lon))
    here = v.x[0:3]
    if not (math.isfinite(lat) and math.isfinite(lon)):
        lat, lon, _ = v.origin.world_to_global(here)
    if not (abs(lat) <= 90 and abs(lon) <= 180):
        return MAV_RESULT_DENIED
    if not math.isfinite(alt):
        z = float(here[2])
    else:
        home_z_m = float(v.autopilot.home_m[2])
        z = v.origin.mavlink_alt_to_world_z(alt, cmd.frame in RELATIVE_FRAMES, home_z_m)
    point = v.origin.global_to_world(lat, lon, v.origin.alt_m + z)
    if float(abs(point).max()) > 1e4:
        return MAV_RESULT_DENIED
    return v.autopilot.reposition(t, point)


def _capabilities(v: CommandTarget, cmd: Command, t: float, wall: float) -> int:
    send_autopilot_version(v)
    return MAV_RESULT_ACCEPTED


def send_autopilot_version(v: CommandTarget) -> None:
    """AUTOPILOT_VERSION with the capability bits MAVSDK and QGroundControl check."""
    zeros8 = [0] * 8
    v.send_after_ack(
        v.mav.autopilot_version_encode(
            CAPABILITIES,
            FLIGHT_SW_VERSION,
            0,
            0,
            0,
            zeros8,
            zeros8,
            zeros8,
            0x26AC,
            0x0011,
            0x5171_0000 + v.sysid,
        )
    )


_HANDLERS: dict[int, Handler] = {
    mavlink2.MAV_CMD_COMPONENT_ARM_DISARM: _arm,
    mavlink2.MAV_CMD_NAV_TAKEOFF: _takeoff,
    mavlink2.MAV_CMD_NAV_LAND: _land,
    mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH: _rtl,
    mavlink2.MAV_CMD_DO_SET_MODE: _set_mode,
    mavlink2.MAV_CMD_MISSION_START: _mission_start,
    mavlink2.MAV_CMD_DO_SET_MISSION_CURRENT: _set_current,
    mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL: _set_interval,
    mavlink2.MAV_CMD_GET_MESSAGE_INTERVAL: _get_interval,
    mavlink2.MAV_CMD_REQUEST_MESSAGE: _request_message,
    mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _capabilities,
    mavlink2.MAV_CMD_DO_REPOSITION: _reposition,
    mavlink2.MAV_CMD_INJECT_FAILURE: inject_failure_command,
}
