"""The vehicle side of the MAVLink mission protocol (mission, fence and rally: types 0, 1, 2).

Upload: MISSION_COUNT -> MISSION_REQUEST_INT(seq) -> MISSION_ITEM_INT ... -> MISSION_ACK.
The vehicle re-sends a request that got no answer after ``FIRST_TIMEOUT_S`` (first request)
or ``ITEM_TIMEOUT_S`` (later ones), at most ``MAX_RETRIES`` times, then gives up with
MAV_MISSION_OPERATION_CANCELLED. Items are checked as they arrive (a bad one ends the upload
with the matching MAV_MISSION_RESULT); the new list replaces the active one only when it is
complete, so a half-uploaded mission is never executed; a complete mission that fails the
feasibility check (an item outside the geofence, :mod:`sitl_sim.autopilot.fence_guard`) is refused
with MAV_MISSION_ERROR and replaces nothing. Duplicates (a re-sent item, a
re-sent MISSION_COUNT, the last item again after the final ACK was lost) are answered
without restarting anything; items ahead of the expected one (reordering) are ignored and
the expected one requested again; a seq beyond the count ends the upload with
MAV_MISSION_INVALID_SEQUENCE. Deprecated MISSION_REQUEST / MISSION_ITEM are accepted and
answered with the _INT forms. Downloads are stateless: every in-range request is answered.
Time-outs use the wall clock (they are link time-outs).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from gcs.frames import degE7
from sitl_sim.autopilot.mission_items import (
    MAV_MISSION_ACCEPTED,
    MAV_MISSION_ERROR,
    MAV_MISSION_INVALID_PARAM5_X,
    MAV_MISSION_INVALID_SEQUENCE,
    MAV_MISSION_NO_SPACE,
    MAV_MISSION_OPERATION_CANCELLED,
    MAV_MISSION_UNSUPPORTED,
    MISSION_TYPE_MISSION,
    SUPPORTED_COMMANDS,
    MissionItem,
    validate,
)

FIRST_TIMEOUT_S = 1.5
"""Re-send the first MISSION_REQUEST_INT after this long without an item, s (standard)."""
ITEM_TIMEOUT_S = 0.25
"""Re-send a later MISSION_REQUEST_INT after this long without an item, s (standard)."""
MAX_RETRIES = 5
"""Re-sends of one request before the upload is cancelled (standard)."""
MAX_ITEMS = 1000
"""Largest list accepted per mission type; a bigger MISSION_COUNT gets NO_SPACE."""
MISSION_TYPE_ALL = 255
DUPLICATE_ACK_WINDOW_S = 5.0
"""After a complete upload, a repeated last item is re-acknowledged for this long, s."""

Partner = tuple[int, int]


@dataclass
class Upload:
    """An upload in progress."""

    partner: Partner
    mission_type: int
    count: int
    items: list[MissionItem] = field(default_factory=list)
    last_request_wall: float = 0.0
    retries: int = 0

    @property
    def expected(self) -> int:
        return len(self.items)


class MissionProtocol:
    """Mission transfers of one vehicle; ``commit(type, items)`` installs a complete list."""

    def __init__(
        self,
        send: Callable[[Any], None],
        mav: Any,
        commit: Callable[[int, list[MissionItem]], None],
        stored: Callable[[int], list[MissionItem]],
        current_seq: Callable[[], int],
    ) -> None:
        self._send = send
        self._mav = mav
        self._commit = commit
        self._stored = stored
        self._current_seq = current_seq
        self.upload: Upload | None = None
        self._last_done: tuple[Partner, int, int, float] | None = None
        self.feasibility: Callable[[int, list[MissionItem]], str | None] | None = None
        """PX4's feasibility check of a complete upload (the geofence): why it is refused."""
        self.handlers: dict[str, Callable[[Any, Partner], None]] = {
            "MISSION_COUNT": self._on_count,
            "MISSION_ITEM_INT": self._on_item_int,
            "MISSION_ITEM": self._on_item_float,
            "MISSION_REQUEST_LIST": self._on_request_list,
            "MISSION_REQUEST_INT": self._on_request,
            "MISSION_REQUEST": self._on_request,
            "MISSION_ACK": self._on_ack,
        }

    # -- outgoing --------------------------------------------------------------------------
    def _ack(self, partner: Partner, result: int, mission_type: int) -> None:
        self._send(self._mav.mission_ack_encode(partner[0], partner[1], result, mission_type))

    def _request(self, up: Upload) -> None:
        up.last_request_wall = time.monotonic()
        msg = self._mav.mission_request_int_encode(
            up.partner[0], up.partner[1], up.expected, up.mission_type
        )
        self._send(msg)

    # -- upload ----------------------------------------------------------------------------
    def _on_count(self, msg: Any, partner: Partner) -> None:
        mtype = int(getattr(msg, "mission_type", 0))
        if mtype not in SUPPORTED_COMMANDS:
            self._ack(partner, MAV_MISSION_UNSUPPORTED, mtype)
            return
        count = int(msg.count)
        up = self.upload
        same = up is not None and (up.partner, up.mission_type, up.count) == (partner, mtype, count)
        if same and up is not None and up.expected == 0:
            self._request(up)  # a re-sent MISSION_COUNT: answer again, do not restart
            return
        if count > MAX_ITEMS:
            self._ack(partner, MAV_MISSION_NO_SPACE, mtype)
            return
        if count == 0:
            self.upload = None
            self._commit(mtype, [])
            self._ack(partner, MAV_MISSION_ACCEPTED, mtype)
            return
        self.upload = Upload(partner, mtype, count)
        self._request(self.upload)

    def _on_item_int(self, msg: Any, partner: Partner) -> None:
        self._on_item(_item_of(msg, int(msg.x), int(msg.y)), partner)

    def _on_item_float(self, msg: Any, partner: Partner) -> None:
        lat, lon = float(msg.x), float(msg.y)
        if not (math.isfinite(lat) and math.isfinite(lon) and abs(lat) < 1e3 and abs(lon) < 1e3):
            if self.upload is not None and self.upload.partner == partner:
                self._fail(MAV_MISSION_INVALID_PARAM5_X)
            return
        self._on_item(_item_of(msg, degE7(lat), degE7(lon)), partner)

    def _on_item(self, item: MissionItem, partner: Partner) -> None:
        up = self.upload
        if up is None or up.partner != partner or up.mission_type != item.mission_type:
            self._maybe_reack(item, partner)
            return
        if item.seq >= up.count:
            self._fail(MAV_MISSION_INVALID_SEQUENCE)
            return
        if item.seq != up.expected:
            if item.seq > up.expected:
                self._request(up)  # reordered: ask for the one we need
            return  # a duplicate of an item we already hold
        result = validate(item)
        if result != MAV_MISSION_ACCEPTED:
            self._fail(result)
            return
        up.items.append(item)
        up.retries = 0
        if up.expected < up.count:
            self._request(up)
            return
        if self.feasibility is not None and self.feasibility(up.mission_type, up.items):
            self._fail(MAV_MISSION_ERROR)  # PX4: the mission is not feasible, nothing replaced
            return
        self.upload = None
        self._commit(up.mission_type, up.items)
        self._last_done = (partner, up.mission_type, up.count, time.monotonic())
        self._ack(partner, MAV_MISSION_ACCEPTED, up.mission_type)

    def _maybe_reack(self, item: MissionItem, partner: Partner) -> None:
        done = self._last_done
        if done is None:
            return
        who, mtype, count, wall = done
        recent = time.monotonic() - wall < DUPLICATE_ACK_WINDOW_S
        if who == partner and mtype == item.mission_type and item.seq == count - 1 and recent:
            self._ack(partner, MAV_MISSION_ACCEPTED, mtype)

    def _fail(self, result: int) -> None:
        up = self.upload
        self.upload = None
        if up is not None:
            self._ack(up.partner, result, up.mission_type)

    def poll(self, wall: float) -> None:
        """Re-send an unanswered request, or cancel the upload after MAX_RETRIES."""
        up = self.upload
        if up is None:
            return
        timeout = FIRST_TIMEOUT_S if up.expected == 0 else ITEM_TIMEOUT_S
        if wall - up.last_request_wall < timeout:
            return
        if up.retries >= MAX_RETRIES:
            self._fail(MAV_MISSION_OPERATION_CANCELLED)
            return
        up.retries += 1
        self._request(up)

    # -- download --------------------------------------------------------------------------
    def _on_request_list(self, msg: Any, partner: Partner) -> None:
        mtype = int(getattr(msg, "mission_type", 0))
        if mtype not in SUPPORTED_COMMANDS:
            self._ack(partner, MAV_MISSION_UNSUPPORTED, mtype)
            return
        count = len(self._stored(mtype))
        self._send(self._mav.mission_count_encode(partner[0], partner[1], count, mtype))

    def _on_request(self, msg: Any, partner: Partner) -> None:
        mtype = int(getattr(msg, "mission_type", 0))
        if mtype not in SUPPORTED_COMMANDS:
            self._ack(partner, MAV_MISSION_UNSUPPORTED, mtype)
            return
        items = self._stored(mtype)
        seq = int(msg.seq)
        if not 0 <= seq < len(items):
            self._ack(partner, MAV_MISSION_INVALID_SEQUENCE, mtype)
            return
        it = items[seq]
        current = int(mtype == MISSION_TYPE_MISSION and seq == self._current_seq())
        self._send(
            self._mav.mission_item_int_encode(
                partner[0],
                partner[1],
                it.seq,
                it.frame,
                it.command,
                current,
                it.autocontinue,
                it.param1,
                it.param2,
                it.param3,
                it.param4,
                it.x,
                it.y,
                it.z,
                mtype,
            )
        )

    def _on_ack(self, msg: Any, partner: Partner) -> None:
        up = self.upload
        if up is not None and up.partner == partner and int(msg.type) != MAV_MISSION_ACCEPTED:
            self.upload = None  # the client cancelled its upload

    def clear(self, mission_type: int, partner: Partner) -> None:
        """MISSION_CLEAR_ALL."""
        if mission_type == MISSION_TYPE_ALL:
            for mtype in SUPPORTED_COMMANDS:
                self._commit(mtype, [])
        elif mission_type in SUPPORTED_COMMANDS:
            self._commit(mission_type, [])
        else:
            self._ack(partner, MAV_MISSION_ERROR, mission_type)
            return
        self._ack(partner, MAV_MISSION_ACCEPTED, mission_type)


def _item_of(msg: Any, x: int, y: int) -> MissionItem:
    """A MISSION_ITEM(_INT) as a MissionItem, with x/y already in 1e-7 degrees."""
    return MissionItem(
        int(msg.seq),
        int(msg.frame),
        int(msg.command),
        int(msg.current),
        int(msg.autocontinue),
        float(msg.param1),
        float(msg.param2),
        float(msg.param3),
        float(msg.param4),
        x,
        y,
        float(msg.z),
        int(getattr(msg, "mission_type", 0)),
    )
