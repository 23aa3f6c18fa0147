"""Telemetry streams at PX4-like default rates, re-timed by SET_MESSAGE_INTERVAL.

Default rates follow PX4's MAVLINK_MODE_NORMAL stream table, rounded to a period that is a
whole number of 20 Hz control ticks: HEARTBEAT 1 Hz, SYS_STATUS 1 Hz, EXTENDED_SYS_STATE
1 Hz, ATTITUDE 20 Hz (PX4: 15), GLOBAL_POSITION_INT 5 Hz, LOCAL_POSITION_NED 5 Hz (PX4: 1),
HOME_POSITION 0.5 Hz, BATTERY_STATUS 0.5 Hz, MISSION_CURRENT 1 Hz (and on change),
GPS_RAW_INT 1 Hz (a perfect 3D fix), VFR_HUD 4 Hz.

Position: what the vehicle REPORTS (LOCAL_POSITION_NED, GLOBAL_POSITION_INT with its
relative altitude, GPS_RAW_INT, VFR_HUD's altitude) is the true position plus the vehicle's
``position_error_m`` (:mod:`sitl_sim.dynamics.disturbance`: zero unless ``--gps-noise-m``);
velocities,
attitude and HOME_POSITION are exact.

Attitude: the plant's world-frame (ENU, yaw 0 = facing east) roll/pitch become NED body
Euler angles through ``gcs.frames.world_attitude_to_ned``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from gcs.frames import degE7, world_attitude_to_ned, world_rates_to_ned, world_to_ned
from sitl_sim.autopilot.battery_failsafe import BatteryLevel
from sitl_sim.autopilot.modes import FlightMode, base_mode
from sitl_sim.dynamics.battery import CAPACITY_MAH, CELLS
from sitl_sim.dynamics.clock import Rates
from sitl_sim.dynamics.plant import FloatArray
from sitl_sim.mavlink.views import TelemetrySource

MSG_HEARTBEAT: int = mavlink2.MAVLINK_MSG_ID_HEARTBEAT
MSG_MISSION_CURRENT: int = mavlink2.MAVLINK_MSG_ID_MISSION_CURRENT
MSG_AUTOPILOT_VERSION: int = mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION
MSG_HOME_POSITION: int = mavlink2.MAVLINK_MSG_ID_HOME_POSITION
"""The message ids other modules name (the tables below use pymavlink's directly)."""

DEFAULT_RATES_HZ: dict[int, float] = {
    mavlink2.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink2.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE: 20.0,
    mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 5.0,
    mavlink2.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    mavlink2.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    mavlink2.MAVLINK_MSG_ID_VFR_HUD: 4.0,
}

MAV_TYPE_QUADROTOR: int = mavlink2.MAV_TYPE_QUADROTOR
MAV_AUTOPILOT_PX4: int = mavlink2.MAV_AUTOPILOT_PX4
MAV_STATE_STANDBY: int = mavlink2.MAV_STATE_STANDBY
MAV_STATE_ACTIVE: int = mavlink2.MAV_STATE_ACTIVE
MAV_STATE_EMERGENCY: int = mavlink2.MAV_STATE_EMERGENCY
SENSORS: int = (
    mavlink2.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink2.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink2.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mavlink2.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink2.MAV_SYS_STATUS_SENSOR_GPS
    | mavlink2.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mavlink2.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | mavlink2.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | mavlink2.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mavlink2.MAV_SYS_STATUS_AHRS
)
"""Gyro, accel, mag, baro, GPS, angular rate / attitude / yaw position control, motors, AHRS."""
PREARM_CHECK: int = mavlink2.MAV_SYS_STATUS_PREARM_CHECK
"""Set in health when arming checks pass."""
CHARGE_STATE: dict[BatteryLevel, int] = {
    BatteryLevel.NONE: mavlink2.MAV_BATTERY_CHARGE_STATE_OK,
    BatteryLevel.LOW: mavlink2.MAV_BATTERY_CHARGE_STATE_LOW,
    BatteryLevel.CRITICAL: mavlink2.MAV_BATTERY_CHARGE_STATE_CRITICAL,
    BatteryLevel.EMERGENCY: mavlink2.MAV_BATTERY_CHARGE_STATE_EMERGENCY,
}
"""BATTERY_STATUS.charge_state of each warning level."""
MISSION_STATE_NO_MISSION: int = mavlink2.MISSION_STATE_NO_MISSION
MISSION_STATE_NOT_STARTED: int = mavlink2.MISSION_STATE_NOT_STARTED
MISSION_STATE_ACTIVE: int = mavlink2.MISSION_STATE_ACTIVE
MISSION_STATE_COMPLETE: int = mavlink2.MISSION_STATE_COMPLETE


class StreamScheduler:
    """Which streams are due at a control tick; periods are whole numbers of ticks."""

    def __init__(self, rates: Rates, defaults: dict[int, float] | None = None) -> None:
        self.rates = rates
        self.defaults = dict(defaults or DEFAULT_RATES_HZ)
        self.period_ticks = {m: rates.ticks_for_rate(hz) for m, hz in self.defaults.items()}
        self._phase = {m: i % max(1, p) for i, (m, p) in enumerate(self.period_ticks.items())}

    def due(self, tick: int) -> list[int]:
        """Message ids to send at this tick."""
        return [m for m, p in self.period_ticks.items() if p > 0 and tick % p == self._phase[m] % p]

    def set_interval(self, msg_id: int, interval_us: float) -> bool:
        """SET_MESSAGE_INTERVAL: -1 disables, 0 restores the default; False if unknown."""
        if msg_id not in self.defaults:
            return False
        if interval_us < 0:
            self.period_ticks[msg_id] = 0
        elif interval_us == 0:
            self.period_ticks[msg_id] = self.rates.ticks_for_rate(self.defaults[msg_id])
        else:
            self.period_ticks[msg_id] = self.rates.ticks_for_interval(interval_us * 1e-6)
        self._phase[msg_id] = 0
        return True

    def interval_us(self, msg_id: int) -> int:
        """Current interval (-1 disabled, 0 unknown)."""
        ticks = self.period_ticks.get(msg_id)
        if ticks is None:
            return 0
        return -1 if ticks == 0 else round(ticks * self.rates.tick_s * 1e6)


def heartbeat(v: TelemetrySource) -> Any:
    ap = v.autopilot
    state = (
        MAV_STATE_EMERGENCY if ap.crashed else (MAV_STATE_ACTIVE if ap.armed else MAV_STATE_STANDBY)
    )
    return v.mav.heartbeat_encode(
        MAV_TYPE_QUADROTOR,
        MAV_AUTOPILOT_PX4,
        base_mode(ap.armed, ap.mode),
        ap.mode.custom_mode,
        state,
        3,
    )


def battery_fraction(v: TelemetrySource) -> float:
    """Remaining charge in [0, 1] (sitl_sim.dynamics.battery)."""
    return float(v.battery.charge_frac)


def sys_status(v: TelemetrySource) -> Any:
    frac = battery_fraction(v)
    health = SENSORS | (PREARM_CHECK if v.autopilot.prearm_ok else 0)
    return v.mav.sys_status_encode(
        SENSORS | PREARM_CHECK,
        SENSORS | PREARM_CHECK,
        health,
        200,
        round(v.battery.voltage_v * 1000),
        round(v.battery.current_a * 100),
        round(frac * 100),
        0,
        0,
        0,
        0,
        0,
        0,
    )


def battery_status(v: TelemetrySource) -> Any:
    """BATTERY_STATUS as PX4 sends it: cell voltages, current, charge left, warning level."""
    frac = battery_fraction(v)
    cell_mv = round(v.battery.voltage_v * 1000 / CELLS)
    cells = [cell_mv] * CELLS + [65535] * (10 - CELLS)
    current_ca = round(v.battery.current_a * 100)
    consumed_mah = round((1.0 - frac) * CAPACITY_MAH)
    return v.mav.battery_status_encode(
        0, 1, 1, 2500, cells, current_ca, consumed_mah, -1, round(frac * 100),
        charge_state=CHARGE_STATE[v.battery_failsafe.level],
    )  # fmt: skip


def attitude(v: TelemetrySource) -> Any:
    roll, pitch, yaw = world_attitude_to_ned(float(v.x[6]), float(v.x[7]), 0.0)
    p, q, r = world_rates_to_ned(float(v.rates_rps[0]), float(v.rates_rps[1]), 0.0)
    return v.mav.attitude_encode(v.time_boot_ms, roll, pitch, yaw, p, q, r)


def reported_position_m(v: TelemetrySource) -> FloatArray:
    """The position the vehicle reports: true position plus the position noise, world m."""
    p: FloatArray = v.x[0:3] + v.position_error_m
    return p


def local_position_ned(v: TelemetrySource) -> Any:
    p = world_to_ned(reported_position_m(v))
    vel = world_to_ned(v.x[3:6])
    return v.mav.local_position_ned_encode(
        v.time_boot_ms,
        float(p[0]),
        float(p[1]),
        float(p[2]),
        float(vel[0]),
        float(vel[1]),
        float(vel[2]),
    )


def global_position_int(v: TelemetrySource) -> Any:
    p = reported_position_m(v)
    lat, lon, alt = v.origin.world_to_global(p)
    vel = world_to_ned(v.x[3:6])
    rel_mm = round((float(p[2]) - float(v.autopilot.home_m[2])) * 1000)
    return v.mav.global_position_int_encode(
        v.time_boot_ms,
        degE7(lat),
        degE7(lon),
        round(alt * 1000),
        rel_mm,
        _cm(vel[0]),
        _cm(vel[1]),
        _cm(vel[2]),
        9000,
    )


def _cm(value: float) -> int:
    return int(np.clip(round(float(value) * 100), -32768, 32767))


GPS_FIX_3D: int = mavlink2.GPS_FIX_TYPE_3D_FIX
GPS_SATELLITES = 12
GPS_EPH_CM = 80
"""Reported horizontal dilution (HDOP x 100) of the simulated fix."""


def gps_raw_int(v: TelemetrySource) -> Any:
    lat, lon, alt = v.origin.world_to_global(reported_position_m(v))
    speed_cms = round(float(np.hypot(v.x[3], v.x[4])) * 100)
    return v.mav.gps_raw_int_encode(
        v.time_boot_ms * 1000, GPS_FIX_3D, degE7(lat), degE7(lon), round(alt * 1000),
        GPS_EPH_CM, GPS_EPH_CM, min(speed_cms, 65534), 9000, GPS_SATELLITES,
    )  # fmt: skip


def vfr_hud(v: TelemetrySource) -> Any:
    ground_speed = float(np.hypot(v.x[3], v.x[4]))
    _, _, alt = v.origin.world_to_global(reported_position_m(v))
    throttle = 50 if v.autopilot.flying else 0
    return v.mav.vfr_hud_encode(ground_speed, ground_speed, 90, throttle, alt, float(v.x[5]))


def home_position(v: TelemetrySource) -> Any:
    home = v.autopilot.home_m
    lat, lon, alt = v.origin.world_to_global(home)
    ned = world_to_ned(home)
    return v.mav.home_position_encode(
        degE7(lat),
        degE7(lon),
        round(alt * 1000),
        float(ned[0]),
        float(ned[1]),
        float(ned[2]),
        [1.0, 0.0, 0.0, 0.0],
        0.0,
        0.0,
        0.0,
        v.time_boot_ms * 1000,
    )


def extended_sys_state(v: TelemetrySource) -> Any:
    return v.mav.extended_sys_state_encode(0, v.autopilot.landed_state)


def mission_current(v: TelemetrySource) -> Any:
    ap = v.autopilot
    total = len(ap.mission)
    if total == 0:
        state = MISSION_STATE_NO_MISSION
    elif ap.mission_finished:
        state = MISSION_STATE_COMPLETE
    elif ap.mode is FlightMode.MISSION and ap.armed:
        state = MISSION_STATE_ACTIVE
    else:
        state = MISSION_STATE_NOT_STARTED
    return v.mav.mission_current_encode(ap.current_seq, total, state, 0)


TRAJECTORY_RATE_HZ = 2.0
"""Rate of TRAJECTORY_REPRESENTATION_WAYPOINTS (the predicted trajectory, issue 13), Hz."""
TRAJECTORY_POINTS = 5
"""Points one TRAJECTORY_REPRESENTATION_WAYPOINTS carries (the message's array size)."""
MSG_TRAJECTORY_WAYPOINTS: int = mavlink2.MAVLINK_MSG_ID_TRAJECTORY_REPRESENTATION_WAYPOINTS
UINT16_MAX = 65535
"""TRAJECTORY_REPRESENTATION_WAYPOINTS.command of a point without a command."""


def trajectory_waypoints(mav: Any, time_usec: int, predicted_m: FloatArray) -> Any:
    """TRAJECTORY_REPRESENTATION_WAYPOINTS of the NMPC's predicted positions (k, 3), world m:
    TRAJECTORY_POINTS of them evenly over the horizon, last one included, local NED (PX4's
    frame for this message); velocities, accelerations, yaw unused (NaN) as the message allows."""
    rows = np.asarray(predicted_m, dtype=np.float64)
    picks = np.linspace(0, len(rows) - 1, min(TRAJECTORY_POINTS, len(rows))).round().astype(int)
    ned = [world_to_ned(rows[i]) for i in picks]
    n = len(ned)
    nan = [float("nan")] * TRAJECTORY_POINTS

    def column(axis: int) -> list[float]:
        return [float(p[axis]) for p in ned] + nan[n:]

    return mav.trajectory_representation_waypoints_encode(
        time_usec, n, column(0), column(1), column(2), *([nan] * 8), [UINT16_MAX] * 5
    )


BUILDERS: dict[int, Callable[[TelemetrySource], Any]] = {
    mavlink2.MAVLINK_MSG_ID_HEARTBEAT: heartbeat,
    mavlink2.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE: attitude,
    mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_ned,
    mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    mavlink2.MAVLINK_MSG_ID_MISSION_CURRENT: mission_current,
    mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS: battery_status,
    mavlink2.MAVLINK_MSG_ID_HOME_POSITION: home_position,
    mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state,
    mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT: gps_raw_int,
    mavlink2.MAVLINK_MSG_ID_VFR_HUD: vfr_hud,
}
