"""What the autopilot answers and reports: MAV_RESULT codes, STATUSTEXT severities, landed
states (MAV_LANDED_STATE) and the events it queues for the vehicle to send."""

from __future__ import annotations

from dataclasses import dataclass

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4

LANDED_ON_GROUND = 1
LANDED_IN_AIR = 2
LANDED_TAKEOFF = 3
LANDED_LANDING = 4

SEV_EMERGENCY = 0
SEV_CRITICAL = 2
SEV_WARNING = 4
SEV_INFO = 6


@dataclass(frozen=True)
class Event:
    """Something the vehicle must tell the world: kind "text", "reached" or "current"."""

    kind: str
    value: int = 0
    text: str = ""
