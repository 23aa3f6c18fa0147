"""OFFBOARD setpoints in: SET_POSITION_TARGET_LOCAL_NED and SET_POSITION_TARGET_GLOBAL_INT
checked and turned into world points for the autopilot (:mod:`sitl_sim.autopilot.offboard`).

A local setpoint is a position (LOCAL_NED, at most MAX_SETPOINT_M from the origin) or a
velocity (at most MAX_SETPOINT_MPS); a global one is a position (GLOBAL_INT or
GLOBAL_RELATIVE_ALT_INT, relative to home). Anything else is refused, counted, and said in a
STATUSTEXT at most once per REFUSAL_TEXT_PERIOD_S. It sees only the autopilot's setpoint input
and home, the world origin and the vehicle's outbox.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from gcs.frames import GeoOrigin, from_degE7, ned_to_world
from sitl_sim.autopilot.codes import SEV_WARNING
from sitl_sim.dynamics.plant import FloatArray
from sitl_sim.mavlink.views import OffboardAutopilot, Outbox

POS_IGNORE: int = (
    mavlink2.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_Z_IGNORE
)
VEL_IGNORE: int = (
    mavlink2.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_VZ_IGNORE
)
MAX_SETPOINT_M = 10_000.0
"""Offboard position setpoints farther than this from the origin are refused, m."""
MAX_SETPOINT_MPS = 20.0
"""Offboard velocity setpoints faster than this are refused, m/s."""
REFUSAL_TEXT_PERIOD_S = 2.0
"""At most one STATUSTEXT about refused setpoints per this many seconds (wall)."""


class OffboardInput:
    """SET_POSITION_TARGET_* of one vehicle."""

    def __init__(self, autopilot: OffboardAutopilot, origin: GeoOrigin, out: Outbox) -> None:
        self.autopilot = autopilot
        self.origin = origin
        self.out = out
        self.refused_setpoints = 0
        self._refusal_wall = -math.inf

    def _refuse(self, wall: float, why: str) -> None:
        self.refused_setpoints += 1
        if wall - self._refusal_wall >= REFUSAL_TEXT_PERIOD_S:
            self._refusal_wall = wall
            self.out.statustext(SEV_WARNING, f"Setpoint refused: {why}")

    def on_local(self, msg: Any, t: float, wall: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED: a position, else a velocity."""
        if int(msg.coordinate_frame) != mavlink2.MAV_FRAME_LOCAL_NED:
            self._refuse(wall, f"frame {msg.coordinate_frame}")
            return
        mask = int(msg.type_mask)
        is_position = not mask & POS_IGNORE
        if is_position:
            world = _world(msg.x, msg.y, msg.z, MAX_SETPOINT_M)
        elif not mask & VEL_IGNORE:
            world = _world(msg.vx, msg.vy, msg.vz, MAX_SETPOINT_MPS)
        else:
            self._refuse(wall, "no position or velocity")
            return
        if world is None:
            self._refuse(wall, "bad position" if is_position else "bad velocity")
        elif is_position:
            self.autopilot.offboard_setpoint(wall, world, None)
        else:
            self.autopilot.offboard_setpoint(wall, None, world)

    def on_global(self, msg: Any, t: float, wall: float) -> None:
        """SET_POSITION_TARGET_GLOBAL_INT: a position (AMSL or relative to home)."""
        frame = int(msg.coordinate_frame)
        relative = frame == mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        if not (relative or frame == mavlink2.MAV_FRAME_GLOBAL_INT) or (
            int(msg.type_mask) & POS_IGNORE
        ):
            self._refuse(wall, "unsupported global setpoint")
            return
        lat, lon, alt = from_degE7(int(msg.lat_int)), from_degE7(int(msg.lon_int)), float(msg.alt)
        if not (abs(lat) <= 90 and abs(lon) <= 180 and math.isfinite(alt) and abs(alt) < 1e4):
            self._refuse(wall, "bad position")
            return
        z_m = self.origin.mavlink_alt_to_world_z(alt, relative, float(self.autopilot.home_m[2]))
        pos = self.origin.global_to_world(lat, lon, self.origin.alt_m + z_m)
        if np.abs(pos).max() > MAX_SETPOINT_M:
            self._refuse(wall, "too far")
            return
        self.autopilot.offboard_setpoint(wall, pos, None)


def _world(north: float, east: float, down: float, limit: float) -> FloatArray | None:
    """A finite NED vector within ``limit`` on each axis, in the world frame; else None."""
    ned = np.array([north, east, down], dtype=np.float64)
    if not (np.isfinite(ned).all() and np.abs(ned).max() <= limit):
        return None
    return ned_to_world(ned)
