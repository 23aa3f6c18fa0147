"""MAVLink mission protocol client: upload and download, one vehicle or a fleet at once.

Per the standard: a timeout of 1500 ms for the first answer (to MISSION_COUNT or
MISSION_REQUEST_LIST), 250 ms per item, at most 5 retries of the same step. Both
MISSION_REQUEST_INT and the deprecated MISSION_REQUEST are answered with MISSION_ITEM_INT;
a repeated request is answered again (lost item); stray or duplicate items are ignored.
Every message carries the vehicle's target_system/target_component, and only that
vehicle's answers are read (subscriptions are per system id).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from gcs.core.items import MissionItem
from gcs.errors import LinkError, MissionRejected
from gcs.link.connection import GCS_SYSTEM_ID, Link

FIRST_TIMEOUT_S = 1.5
ITEM_TIMEOUT_S = 0.25
MAX_RETRIES = 5
MAV_MISSION_ACCEPTED = 0
MAV_MISSION_TYPE_MISSION = 0
_TARGET_COMPONENT = 1


def mission_result_name(result: int) -> str:
    """MAV_MISSION_RESULT value as its enum name."""
    entry = mavlink2.enums["MAV_MISSION_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_MISSION_RESULT_{result}"


def _for_us(msg: Any) -> bool:
    return getattr(msg, "target_system", 0) in (0, GCS_SYSTEM_ID) and (
        getattr(msg, "mission_type", 0) == MAV_MISSION_TYPE_MISSION
    )


def _item_msg(link: Link, sysid: int, item: MissionItem) -> Any:
    p1, p2, p3, p4 = item.params
    return link.mav.mission_item_int_encode(
        sysid, _TARGET_COMPONENT, item.seq, item.frame, item.command,
        int(item.current), int(item.autocontinue), p1, p2, p3, p4,
        item.lat_e7, item.lon_e7, item.alt_m, MAV_MISSION_TYPE_MISSION,
    )  # fmt: skip


def upload_mission(
    link: Link, sysid: int, items: Sequence[MissionItem], *, max_retries: int = MAX_RETRIES
) -> int:
    """Upload a mission to one vehicle; returns the retries it took.

    Raises MissionRejected (with the MAV_MISSION_RESULT name) or LinkError (no answer).
    """
    if [it.seq for it in items] != list(range(len(items))):
        raise LinkError("mission items must be numbered 0..n-1 in order")
    kinds = ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"]
    total_retries = 0
    with link.subscribe(sysid, kinds) as sub:
        last_sent = link.mav.mission_count_encode(sysid, _TARGET_COMPONENT, len(items), 0)
        link.send(sysid, last_sent)
        timeout_s, highest, step_retries = FIRST_TIMEOUT_S, -1, 0
        while True:
            msg = sub.get(timeout_s)
            if msg is None:  # resend what the vehicle has not answered yet
                step_retries, total_retries = step_retries + 1, total_retries + 1
                if step_retries > max_retries:
                    what = "MISSION_COUNT" if highest < 0 else f"item {highest}"
                    raise LinkError(
                        f"system id {sysid}: mission upload got no answer to {what} "
                        f"after {max_retries} retries"
                    )
                link.send(sysid, last_sent)
                continue
            if not _for_us(msg):
                continue
            if msg.get_type() == "MISSION_ACK":
                if msg.type != MAV_MISSION_ACCEPTED:
                    raise MissionRejected(
                        f"system id {sysid} rejected the mission: {mission_result_name(msg.type)}"
                    )
                if highest == len(items) - 1:
                    return total_retries
                continue  # a stale ACK (of an earlier upload): not every item was sent yet
            if not 0 <= msg.seq < len(items):
                continue
            item_msg = _item_msg(link, sysid, items[msg.seq])
            link.send(sysid, item_msg)  # a repeated or stale request is answered again
            if msg.seq > highest:
                highest, last_sent, step_retries = msg.seq, item_msg, 0
                timeout_s = ITEM_TIMEOUT_S


def download_mission(
    link: Link, sysid: int, *, max_retries: int = MAX_RETRIES
) -> list[MissionItem]:
    """Download the mission a vehicle holds.

    Only this side retries in a download (the vehicle answers requests), so on a lossy link
    it needs more retries than an upload: at 30 % loss each way, 5 retries per item fail
    about 2 % of the items.
    """
    kinds = ["MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM"]
    with link.subscribe(sysid, kinds) as sub:
        count_msg = _request(
            link, sysid, sub, link.mav.mission_request_list_encode(sysid, _TARGET_COMPONENT, 0),
            None, FIRST_TIMEOUT_S, "MISSION_REQUEST_LIST", max_retries,
        )  # fmt: skip
        items: list[MissionItem] = []
        for seq in range(count_msg.count):
            msg = _request(
                link, sysid, sub,
                link.mav.mission_request_int_encode(sysid, _TARGET_COMPONENT, seq, 0),
                seq,
                ITEM_TIMEOUT_S, f"MISSION_REQUEST_INT {seq}", max_retries,
            )  # fmt: skip
            items.append(_from_msg(msg))
    link.send(sysid, link.mav.mission_ack_encode(sysid, _TARGET_COMPONENT, 0, 0))
    return items


def _request(
    link: Link,
    sysid: int,
    sub: Any,
    request: Any,
    seq: int | None,
    timeout_s: float,
    what: str,
    max_retries: int,
) -> Any:
    for _attempt in range(max_retries + 1):
        link.send(sysid, request)
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            msg = sub.get(left)
            if msg is None or not _for_us(msg):
                continue
            is_count = msg.get_type() == "MISSION_COUNT"
            if (seq is None and is_count) or (seq is not None and not is_count and msg.seq == seq):
                return msg
    raise LinkError(f"system id {sysid}: no answer to {what} after {max_retries} retries")


def _from_msg(msg: Any) -> MissionItem:
    if msg.get_type() == "MISSION_ITEM":  # float degrees: convert to the _INT form
        lat_e7, lon_e7 = round(msg.x * 1e7), round(msg.y * 1e7)
        frame = {0: 5, 3: 6}.get(msg.frame, msg.frame)
    else:
        lat_e7, lon_e7, frame = msg.x, msg.y, msg.frame
    return MissionItem(
        seq=msg.seq,
        command=msg.command,
        frame=frame,
        params=(msg.param1, msg.param2, msg.param3, msg.param4),
        lat_e7=lat_e7,
        lon_e7=lon_e7,
        alt_m=msg.z,
        current=bool(msg.current),
        autocontinue=bool(msg.autocontinue),
    )


def upload_all(link: Link, missions: Mapping[int, Sequence[MissionItem]]) -> dict[int, int]:
    """Upload to every vehicle concurrently; returns retries by system id.

    Raises the first failure (by system id) after every transfer has finished.
    """
    if not missions:
        return {}
    with ThreadPoolExecutor(max_workers=min(16, len(missions))) as pool:
        futures = {s: pool.submit(upload_mission, link, s, items) for s, items in missions.items()}
    errors = {s: f.exception() for s, f in futures.items() if f.exception() is not None}
    if errors:
        first = min(errors)
        raise errors[first]  # type: ignore[misc]
    return {s: f.result() for s, f in futures.items()}
