"""Mission items as plain data (no pymavlink): what is uploaded, exported and imported.

One :class:`MissionItem` mirrors MAVLink's MISSION_ITEM_INT: ``x``/``y`` are latitude and
longitude in degE7 for global frames, ``z`` is altitude in metres (AMSL for
MAV_FRAME_GLOBAL_INT).
"""

from __future__ import annotations

from dataclasses import dataclass

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_NAV_DELAY = 93
MAV_CMD_DO_CHANGE_SPEED = 178

MAV_FRAME_GLOBAL = 0
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_FRAME_GLOBAL_INT = 5
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
MAV_FRAME_MISSION = 2

NAV_COMMANDS = (
    MAV_CMD_NAV_WAYPOINT,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_DELAY,
)


@dataclass(frozen=True)
class MissionItem:
    """One item of a mission (MISSION_ITEM_INT fields, without addressing)."""

    seq: int
    """Index in the mission, from 0."""
    command: int
    """MAV_CMD id."""
    frame: int = MAV_FRAME_GLOBAL_INT
    """MAV_FRAME id."""
    params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    """param1..param4 of the command."""
    lat_e7: int = 0
    """Latitude, degE7 (MISSION_ITEM_INT x)."""
    lon_e7: int = 0
    """Longitude, degE7 (MISSION_ITEM_INT y)."""
    alt_m: float = 0.0
    """Altitude, metres, in the item's frame (MISSION_ITEM_INT z)."""
    current: bool = False
    """The item the mission starts at."""
    autocontinue: bool = True
    """Go on to the next item when this one is done."""

    def same_content(self, other: MissionItem) -> bool:
        """Equal as a vehicle stores it: alt compared at float32 precision."""
        return (
            self.seq == other.seq
            and self.command == other.command
            and self.frame == other.frame
            and self.lat_e7 == other.lat_e7
            and self.lon_e7 == other.lon_e7
            and abs(self.alt_m - other.alt_m) <= 1e-3 * max(1.0, abs(self.alt_m))
            and all(abs(a - b) <= 1e-4 for a, b in zip(self.params, other.params, strict=True))
        )
