"""Mission items in their wire form, their validation, and their conversion to world points.

Items are stored as MISSION_ITEM_INT carries them (lat/lon in degE7, alt in metres);
deprecated MISSION_ITEM (float degrees) is converted on receipt. Frames: MAV_FRAME_GLOBAL
(0) and GLOBAL_INT (5) give the altitude AMSL, GLOBAL_RELATIVE_ALT (3) and its _INT form (6)
give it above home; commands without a position also accept MAV_FRAME_MISSION (2).
Conversion to the world frame goes through ``gcs.frames.GeoOrigin`` (PX4's projection).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gcs.frames import GeoOrigin, from_degE7

# The MAVLink ids are said once, in gcs.mission.items (pure, checked against pymavlink).
from gcs.mission.items import MAV_CMD_DO_CHANGE_SPEED as MAV_CMD_DO_CHANGE_SPEED
from gcs.mission.items import MAV_CMD_NAV_DELAY as MAV_CMD_NAV_DELAY
from gcs.mission.items import MAV_CMD_NAV_LAND as MAV_CMD_NAV_LAND
from gcs.mission.items import MAV_CMD_NAV_RETURN_TO_LAUNCH as MAV_CMD_NAV_RETURN_TO_LAUNCH
from gcs.mission.items import MAV_CMD_NAV_TAKEOFF as MAV_CMD_NAV_TAKEOFF
from gcs.mission.items import MAV_CMD_NAV_WAYPOINT as MAV_CMD_NAV_WAYPOINT
from gcs.mission.items import (
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_MISSION,
)
from sitl_sim.dynamics.plant import FloatArray

MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION = 5003
MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION = 5004
MAV_CMD_NAV_RALLY_POINT = 5100

FRAME_GLOBAL = MAV_FRAME_GLOBAL
FRAME_MISSION = MAV_FRAME_MISSION
FRAME_GLOBAL_RELATIVE_ALT = MAV_FRAME_GLOBAL_RELATIVE_ALT
FRAME_GLOBAL_INT = MAV_FRAME_GLOBAL_INT
FRAME_GLOBAL_RELATIVE_ALT_INT = MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
GLOBAL_FRAMES = frozenset({FRAME_GLOBAL, FRAME_GLOBAL_INT})
RELATIVE_FRAMES = frozenset({FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT})
POSITION_FRAMES = GLOBAL_FRAMES | RELATIVE_FRAMES

MISSION_TYPE_MISSION = 0
MISSION_TYPE_FENCE = 1
MISSION_TYPE_RALLY = 2

POSITION_COMMANDS = frozenset({MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LAND, MAV_CMD_NAV_TAKEOFF})
SUPPORTED_COMMANDS: dict[int, frozenset[int]] = {
    MISSION_TYPE_MISSION: POSITION_COMMANDS
    | {MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_CMD_DO_CHANGE_SPEED, MAV_CMD_NAV_DELAY},
    MISSION_TYPE_FENCE: frozenset(range(5001, 5005)),
    MISSION_TYPE_RALLY: frozenset({MAV_CMD_NAV_RALLY_POINT}),
}

# MAV_MISSION_RESULT
MAV_MISSION_ACCEPTED = 0
MAV_MISSION_ERROR = 1
MAV_MISSION_UNSUPPORTED_FRAME = 2
MAV_MISSION_UNSUPPORTED = 3
MAV_MISSION_NO_SPACE = 4
MAV_MISSION_INVALID_PARAM5_X = 10
MAV_MISSION_INVALID_PARAM6_Y = 11
MAV_MISSION_INVALID_PARAM7 = 12
MAV_MISSION_INVALID_SEQUENCE = 13
MAV_MISSION_DENIED = 14
MAV_MISSION_OPERATION_CANCELLED = 15


@dataclass(frozen=True)
class MissionItem:
    """One item as MISSION_ITEM_INT carries it."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = MISSION_TYPE_MISSION

    @property
    def lat_deg(self) -> float:
        return from_degE7(self.x)

    @property
    def lon_deg(self) -> float:
        return from_degE7(self.y)

    @property
    def has_latlon(self) -> bool:
        """False for (0, 0), PX4's "current position" for takeoff and land."""
        return not (self.x == 0 and self.y == 0)


def validate(item: MissionItem) -> int:
    """MAV_MISSION_RESULT for one item: ACCEPTED or the reason it is refused."""
    supported = SUPPORTED_COMMANDS.get(item.mission_type)
    if supported is None or item.command not in supported:
        return MAV_MISSION_UNSUPPORTED
    needs_position = item.command in POSITION_COMMANDS or item.mission_type != MISSION_TYPE_MISSION
    if needs_position and item.frame not in POSITION_FRAMES:
        return MAV_MISSION_UNSUPPORTED_FRAME
    if not needs_position and item.frame not in POSITION_FRAMES | {FRAME_MISSION}:
        return MAV_MISSION_UNSUPPORTED_FRAME
    if not needs_position:
        return MAV_MISSION_ACCEPTED
    if not -90.0 <= item.lat_deg <= 90.0:
        return MAV_MISSION_INVALID_PARAM5_X
    if not -180.0 <= item.lon_deg <= 180.0:
        return MAV_MISSION_INVALID_PARAM6_Y
    z_optional = item.command in (MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_LAND)
    if not (math.isfinite(item.z) or (z_optional and math.isnan(item.z))):
        return MAV_MISSION_INVALID_PARAM7
    if math.isfinite(item.z) and abs(item.z) > 1e5:
        return MAV_MISSION_INVALID_PARAM7
    if item.command == MAV_CMD_NAV_WAYPOINT and not item.has_latlon:
        return MAV_MISSION_INVALID_PARAM5_X
    return MAV_MISSION_ACCEPTED


def item_altitude_world_z(item: MissionItem, origin: GeoOrigin, home_world_m: FloatArray) -> float:
    """World z of an item's altitude (NaN stays NaN): AMSL or above home by frame."""
    return origin.mavlink_alt_to_world_z(
        item.z, item.frame in RELATIVE_FRAMES, float(home_world_m[2])
    )


def item_world_xy(item: MissionItem, origin: GeoOrigin) -> tuple[float, float]:
    """World (east, north) of an item's lat/lon."""
    north_m, east_m = origin.latlon_to_ned(item.lat_deg, item.lon_deg)
    return east_m, north_m


def item_world_point(
    item: MissionItem, origin: GeoOrigin, home_world_m: FloatArray, here_m: FloatArray
) -> FloatArray:
    """World point of an item; missing lat/lon or altitude fall back to ``here_m``'s."""
    point = np.array(here_m, dtype=np.float64)
    if item.has_latlon:
        point[0], point[1] = item_world_xy(item, origin)
    z = item_altitude_world_z(item, origin, home_world_m)
    if math.isfinite(z):
        point[2] = z
    return point
