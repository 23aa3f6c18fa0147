"""Retransmitted commands are answered, not executed twice.

The MAVLink command protocol re-sends a command whose COMMAND_ACK was lost, with
``confirmation`` incremented; a lossy link may also deliver one packet twice. Most commands
are idempotent (arming an armed vehicle is ACCEPTED at once), but MISSION_START is not:
executed again it sends a vehicle that is already climbing back to the mission's first item.
MAVLink's guide ("Redundancy and Message/Command De-duplication") asks receivers to make
such repeats harmless. A command equal to the sender's previous one (same command, params
and frame) that is a retransmission (a higher confirmation within RETRANSMIT_WINDOW_S) or a
link duplicate (the same confirmation within DUPLICATE_WINDOW_S) gets the previous result
again and is not run. Requests for data (REQUEST_MESSAGE and the like) always run: their
answer may have been lost with the ACK.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

RETRANSMIT_WINDOW_S = 5.0
"""A re-send with a higher confirmation this soon after the first is a retry, wall s."""
DUPLICATE_WINDOW_S = 0.5
"""The same packet again this soon is a link duplicate, wall s."""
ALWAYS_RUN = frozenset(
    {
        mavlink2.MAV_CMD_REQUEST_MESSAGE,
        mavlink2.MAV_CMD_GET_MESSAGE_INTERVAL,
        mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
    }
)
"""Commands whose repeat must be answered with their data again."""

Key = tuple[int, str, int | None]
"""(command, repr of its params, COMMAND_INT frame or None)."""


@dataclass
class _Last:
    key: Key
    confirmation: int
    wall_s: float
    result: int


class CommandDedupe:
    """The last command of every sender, and its result."""

    def __init__(self) -> None:
        self._last: dict[tuple[int, int], _Last] = {}

    def repeat_result(
        self, sender: tuple[int, int], key: Key, confirmation: int, wall_s: float
    ) -> int | None:
        """The earlier result if this command is a repeat of the sender's last one, else None."""
        if key[0] in ALWAYS_RUN:
            return None
        last = self._last.get(sender)
        if last is None or last.key != key:
            return None
        age_s = wall_s - last.wall_s
        retry = confirmation > last.confirmation and age_s <= RETRANSMIT_WINDOW_S
        duplicate = confirmation == last.confirmation and age_s <= DUPLICATE_WINDOW_S
        if retry:
            last.confirmation = confirmation
        return last.result if retry or duplicate else None

    def ran(
        self, sender: tuple[int, int], key: Key, confirmation: int, wall_s: float, result: int
    ) -> None:
        """Remember a command that was executed."""
        self._last[sender] = _Last(key, confirmation, wall_s, result)
