"""Per-vehicle state, updated from received MAVLink messages, read as frozen snapshots.

The receive thread calls :meth:`VehicleState.apply` for every message of one system id;
everyone else reads :meth:`VehicleState.snapshot` (a frozen copy) and :meth:`track_from`.
Only the newest ``TRACK_WINDOW`` track samples stay in memory (a long flight's memory stays
flat); the whole track is in the vehicle's .tlog (:func:`gcs.link.tlog.read_track`).
Position is in the world frame (x east, y north, z up), converted from GLOBAL_POSITION_INT
with the mission's geodetic origin through :mod:`gcs.frames` (frame-independent of where the
vehicle's local NED origin is).
"""

from __future__ import annotations

import itertools
import threading
import time
from collections import deque
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from gcs.frames import GeoOrigin, from_degE7, ned_to_world
from gcs.track import TrackSample

Vec3 = tuple[float, float, float]


def _enum_names(enum: str) -> dict[int, str]:
    return {v: e.name for v, e in mavlink2.enums[enum].items() if not e.name.endswith("_ENUM_END")}


def _px4_names(prefix: str) -> dict[int, str]:
    """PX4's custom mode numbers (pymavlink's mavutil) -> their names without ``prefix``."""
    return {
        getattr(mavutil, n): n.removeprefix(prefix) for n in dir(mavutil) if n.startswith(prefix)
    }


MAV = mavlink2
MAV_STATE_EMERGENCY = MAV.MAV_STATE_EMERGENCY
MAV_TYPE_GCS = MAV.MAV_TYPE_GCS
LANDED_STATES = {
    v: name.removeprefix("MAV_LANDED_STATE_") for v, name in _enum_names("MAV_LANDED_STATE").items()
}
"""EXTENDED_SYS_STATE.landed_state -> "UNDEFINED", "ON_GROUND", "IN_AIR", "TAKEOFF", ..."""
_PX4_MAIN = _px4_names("PX4_CUSTOM_MAIN_MODE_")
_PX4_AUTO = _px4_names("PX4_CUSTOM_SUB_MODE_AUTO_")
_TRACK_MIN_STEP_M = 0.02
_TRACK_MAX_GAP_S = 1.0
TRACK_WINDOW = 1024
"""Track samples kept in memory per vehicle (minutes of flight; older ones are dropped)."""


def px4_mode_name(custom_mode: int) -> str:
    """PX4 custom_mode ((main << 16) | (sub << 24)) as "AUTO.MISSION", "OFFBOARD", ..."""
    main = (custom_mode >> 16) & 0xFF
    sub = (custom_mode >> 24) & 0xFF
    name = _PX4_MAIN.get(main, f"MODE{main}")
    if main == mavutil.PX4_CUSTOM_MAIN_MODE_AUTO:
        return f"AUTO.{_PX4_AUTO.get(sub, str(sub))}"
    return name


@dataclass(frozen=True)
class VehicleSnapshot:
    """What is known of one vehicle at one instant."""

    sysid: int
    mode: str = "UNKNOWN"
    custom_mode: int = 0
    armed: bool = False
    system_status: int = 0
    crashed: bool = False
    landed_state: str = "UNDEFINED"
    p_world_m: Vec3 | None = None
    v_world_mps: Vec3 | None = None
    t_boot_s: float = -1.0
    """Vehicle time of the newest position (GLOBAL_POSITION_INT), s; -1 before one."""
    battery_remaining_pct: int = -1
    battery_voltage_v: float = 0.0
    mission_seq: int = -1
    mission_total: int = 0
    last_reached_seq: int = -1
    heartbeats: int = 0
    last_heard_s: float = 0.0
    """Monotonic time of the last message from this vehicle."""
    last_heartbeat_s: float = 0.0
    """Monotonic time of the last heartbeat."""
    predicted_world_m: tuple[Vec3, ...] = ()
    """The vehicle's own predicted positions over its controller's horizon (its latest
    TRAJECTORY_REPRESENTATION_WAYPOINTS), world metres; () before one with a known home."""
    predicted_heard_s: float = 0.0
    """Monotonic time the predicted positions were received."""

    def prediction_age_s(self, now_s: float | None = None) -> float:
        """Seconds since the predicted positions were received (inf if never)."""
        if not self.predicted_world_m:
            return float("inf")
        return (time.monotonic() if now_s is None else now_s) - self.predicted_heard_s

    def age_s(self, now_s: float | None = None) -> float:
        """Seconds since the last heartbeat (inf if none yet)."""
        if self.heartbeats == 0:
            return float("inf")
        return (time.monotonic() if now_s is None else now_s) - self.last_heartbeat_s

    @property
    def on_ground(self) -> bool:
        """Landed state ON_GROUND, or disarmed when the vehicle does not report it."""
        if self.landed_state == "UNDEFINED":
            return not self.armed
        return self.landed_state == "ON_GROUND"


class VehicleState:
    """Mutable state of one vehicle; thread-safe."""

    def __init__(self, sysid: int, geo: GeoOrigin, statustext_maxlen: int = 200) -> None:
        self._geo = geo
        self._lock = threading.Lock()
        self._snap = VehicleSnapshot(sysid=sysid)
        self._track: deque[TrackSample] = deque(maxlen=TRACK_WINDOW)
        self._track_end = 0
        """Samples ever recorded: the index one past the newest."""
        self.statustexts: deque[tuple[float, int, str]] = deque(maxlen=statustext_maxlen)
        self._local_offset_m: NDArray[np.float64] | None = None
        """World position of the vehicle's local NED origin (from HOME_POSITION, which has
        the home both ways), for messages given in its local frame."""

    def snapshot(self) -> VehicleSnapshot:
        """A frozen copy of the current state."""
        with self._lock:
            return self._snap

    def track_from(self, index: int) -> tuple[list[TrackSample], int]:
        """Samples recorded from index ``index`` on (those still in the window), and the
        index to pass next time. Indices count every sample ever recorded."""
        with self._lock:
            end = self._track_end
            n = min(max(end - index, 0), len(self._track))  # read from the newest end
            return list(itertools.islice(reversed(self._track), n))[::-1], end

    def latest_sample(self) -> TrackSample | None:
        """The newest track sample, if any."""
        with self._lock:
            return self._track[-1] if self._track else None

    def last_statustext(self) -> str | None:
        """The newest STATUSTEXT not yet drained, without draining it."""
        with self._lock:
            return self.statustexts[-1][2] if self.statustexts else None

    def drain_statustexts(self) -> list[tuple[float, int, str]]:
        """STATUSTEXTs received since the last call: (monotonic time, severity, text)."""
        with self._lock:
            out = list(self.statustexts)
            self.statustexts.clear()
            return out

    def apply(self, msg: Any, now_s: float | None = None) -> None:
        """Update from one received message of this vehicle."""
        now = time.monotonic() if now_s is None else now_s
        handler = getattr(self, "_on_" + msg.get_type().lower(), None)
        with self._lock:
            self._snap = replace(self._snap, last_heard_s=now)
            if handler is not None:
                handler(msg, now)

    def _set(self, **changes: Any) -> None:
        self._snap = replace(self._snap, **changes)

    def _on_heartbeat(self, msg: Any, now: float) -> None:
        if msg.get_srcComponent() != 1 or msg.type == MAV_TYPE_GCS:
            return
        s = self._snap
        self._set(
            mode=px4_mode_name(msg.custom_mode),
            custom_mode=msg.custom_mode,
            armed=bool(msg.base_mode & 128),
            system_status=msg.system_status,
            crashed=s.crashed or msg.system_status == MAV_STATE_EMERGENCY,
            heartbeats=s.heartbeats + 1,
            last_heartbeat_s=now,
        )

    def _on_global_position_int(self, msg: Any, now: float) -> None:
        p = self._geo.global_to_world(from_degE7(msg.lat), from_degE7(msg.lon), msg.alt / 1000.0)
        p_world = (float(p[0]), float(p[1]), float(p[2]))
        ve = ned_to_world(np.array([msg.vx, msg.vy, msg.vz], dtype=np.float64) / 100.0)
        v_world = (float(ve[0]), float(ve[1]), float(ve[2]))
        t_boot_s = msg.time_boot_ms / 1000.0
        self._set(p_world_m=p_world, v_world_mps=v_world, t_boot_s=t_boot_s)
        self._record(now, t_boot_s, p_world)

    def _record(self, now: float, t_boot_s: float, p: Vec3) -> None:
        seq = self._snap.mission_seq
        if self._track:
            last = self._track[-1]
            step = sum((a - b) ** 2 for a, b in zip(p, last.p_world_m, strict=True)) ** 0.5
            fresh = step >= _TRACK_MIN_STEP_M or now - last.t_wall_s >= _TRACK_MAX_GAP_S
            if not fresh and seq == last.mission_seq:
                return
        self._track.append(TrackSample(now, t_boot_s, p, seq))
        self._track_end += 1

    def _on_sys_status(self, msg: Any, now: float) -> None:
        self._set(
            battery_remaining_pct=msg.battery_remaining,
            battery_voltage_v=msg.voltage_battery / 1000.0,
        )

    def _on_extended_sys_state(self, msg: Any, now: float) -> None:
        self._set(landed_state=LANDED_STATES.get(msg.landed_state, "UNDEFINED"))

    def _on_mission_current(self, msg: Any, now: float) -> None:
        total = getattr(msg, "total", 0)
        self._set(mission_seq=msg.seq, mission_total=total if total != 0xFFFF else 0)

    def _on_mission_item_reached(self, msg: Any, now: float) -> None:
        self._set(last_reached_seq=msg.seq)

    def _on_home_position(self, msg: Any, now: float) -> None:
        if msg.get_srcComponent() != 1:
            return
        home = self._geo.global_to_world(
            from_degE7(msg.latitude), from_degE7(msg.longitude), msg.altitude / 1000.0
        )
        local = ned_to_world(np.array([msg.x, msg.y, msg.z], dtype=np.float64))
        self._local_offset_m = np.asarray(home, dtype=np.float64) - local

    def _on_trajectory_representation_waypoints(self, msg: Any, now: float) -> None:
        if msg.get_srcComponent() != 1 or self._local_offset_m is None:
            return
        n = max(0, min(int(msg.valid_points), len(msg.pos_x)))
        ned = np.array([msg.pos_x[:n], msg.pos_y[:n], msg.pos_z[:n]], dtype=np.float64).T
        ned = ned[np.isfinite(ned).all(axis=1)]
        world = ned_to_world(ned.reshape(-1, 3)) + self._local_offset_m
        points = tuple((float(p[0]), float(p[1]), float(p[2])) for p in world)
        self._set(predicted_world_m=points, predicted_heard_s=now)

    def _on_statustext(self, msg: Any, now: float) -> None:
        self.statustexts.append((now, msg.severity, str(msg.text)))
