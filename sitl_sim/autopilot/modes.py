"""PX4 flight modes and their MAVLink encoding in HEARTBEAT.custom_mode.

PX4 packs its main and sub mode into the 32-bit custom_mode as
``(main << 16) | (sub << 24)`` (``px4_custom_mode.h``): AUTO.MISSION = 0x04040000,
OFFBOARD = 0x00060000. base_mode carries MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and, when armed,
MAV_MODE_FLAG_SAFETY_ARMED.
"""

from __future__ import annotations

from enum import Enum

MAIN_MANUAL = 1
MAIN_ALTCTL = 2
MAIN_POSCTL = 3
MAIN_AUTO = 4
MAIN_ACRO = 5
MAIN_OFFBOARD = 6
MAIN_STABILIZED = 7

SUB_AUTO_READY = 1
SUB_AUTO_TAKEOFF = 2
SUB_AUTO_LOITER = 3
SUB_AUTO_MISSION = 4
SUB_AUTO_RTL = 5
SUB_AUTO_LAND = 6

BASE_MODE_CUSTOM_MODE_ENABLED = 1
"""MAV_MODE_FLAG_CUSTOM_MODE_ENABLED."""
BASE_MODE_STABILIZE_ENABLED = 16
BASE_MODE_GUIDED_ENABLED = 8
BASE_MODE_AUTO_ENABLED = 4
BASE_MODE_SAFETY_ARMED = 128
"""MAV_MODE_FLAG_SAFETY_ARMED."""


class FlightMode(Enum):
    """The PX4 modes this simulator flies; value = (main mode, sub mode)."""

    TAKEOFF = (MAIN_AUTO, SUB_AUTO_TAKEOFF)
    HOLD = (MAIN_AUTO, SUB_AUTO_LOITER)
    MISSION = (MAIN_AUTO, SUB_AUTO_MISSION)
    RTL = (MAIN_AUTO, SUB_AUTO_RTL)
    LAND = (MAIN_AUTO, SUB_AUTO_LAND)
    OFFBOARD = (MAIN_OFFBOARD, 0)

    @property
    def custom_mode(self) -> int:
        """HEARTBEAT.custom_mode of this mode."""
        main, sub = self.value
        return encode_custom_mode(main, sub)

    @property
    def label(self) -> str:
        """PX4's name, e.g. "AUTO.MISSION"."""
        return _LABELS[self]


_LABELS = {
    FlightMode.TAKEOFF: "AUTO.TAKEOFF",
    FlightMode.HOLD: "AUTO.LOITER",
    FlightMode.MISSION: "AUTO.MISSION",
    FlightMode.RTL: "AUTO.RTL",
    FlightMode.LAND: "AUTO.LAND",
    FlightMode.OFFBOARD: "OFFBOARD",
}

RC_ONLY_MAIN_MODES = frozenset({MAIN_MANUAL, MAIN_ALTCTL, MAIN_POSCTL, MAIN_ACRO, MAIN_STABILIZED})
"""Main modes that need a remote control (a simulated vehicle has none: PX4 rejects them)."""


def encode_custom_mode(main: int, sub: int) -> int:
    """PX4 custom_mode from main and sub mode."""
    return ((main & 0xFF) << 16) | ((sub & 0xFF) << 24)


def decode_custom_mode(custom_mode: int) -> tuple[int, int]:
    """(main, sub) from a PX4 custom_mode."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def mode_from_main_sub(main: int, sub: int) -> FlightMode | None:
    """The FlightMode for a DO_SET_MODE request (sub is ignored outside AUTO), or None."""
    if main == MAIN_OFFBOARD:
        return FlightMode.OFFBOARD
    if main != MAIN_AUTO:
        return None
    for mode in FlightMode:
        if mode.value == (main, sub):
            return mode
    return None


def base_mode(armed: bool, mode: FlightMode) -> int:
    """HEARTBEAT.base_mode as PX4 reports it."""
    flags = BASE_MODE_CUSTOM_MODE_ENABLED | BASE_MODE_STABILIZE_ENABLED | BASE_MODE_GUIDED_ENABLED
    if mode is not FlightMode.OFFBOARD:
        flags |= BASE_MODE_AUTO_ENABLED
    if armed:
        flags |= BASE_MODE_SAFETY_ARMED
    return flags
