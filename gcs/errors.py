"""The ground station's exception hierarchy: every error gcs raises derives from GcsError."""

from __future__ import annotations


class GcsError(Exception):
    """Base of every error raised by the ground station."""


class MissionError(GcsError):
    """A mission file is invalid: names the file, the field and what is wrong."""

    def __init__(self, path: str, field: str, problem: str) -> None:
        self.path = path
        self.field = field
        self.problem = problem
        super().__init__(f"{path}: {field}: {problem}")


class MapError(GcsError):
    """A map file is missing, unreadable or not an OctoMap."""


class OutputError(GcsError):
    """An output file or folder cannot be written where the user asked."""


class PlanningError(GcsError):
    """Planning failed: a start or goal outside the grid, the same voxel, an obstacle."""


class AssignmentError(GcsError):
    """No complete assignment exists, or a cost matrix is malformed."""


class LinkError(GcsError):
    """A MAVLink link problem: a vehicle that never appears, no answer after retries."""


MAV_RESULT_TEMPORARILY_REJECTED = 1
"""MAV_RESULT values the core acts on, without pymavlink (tests/test_mavlink_ids.py checks
them against pymavlink's)."""
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3


class CommandDenied(LinkError):
    """A vehicle answered a command with a MAV_RESULT other than ACCEPTED."""

    def __init__(self, message: str, result: int | None = None) -> None:
        super().__init__(message)
        self.result = result
        """The COMMAND_ACK's MAV_RESULT (None: a parameter the vehicle did not take)."""


class MissionRejected(LinkError):
    """A vehicle answered a mission upload with a MAV_MISSION_RESULT other than ACCEPTED."""
