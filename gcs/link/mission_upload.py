"""MAVLink mission protocol client: upload and download, one vehicle or a fleet at once.

Per the standard: a timeout of 1500 ms for the first answer (to MISSION_COUNT or
MISSION_REQUEST_LIST), 250 ms per item, at most 5 retries of the same step. Both
MISSION_REQUEST_INT and the deprecated MISSION_REQUEST are answered with MISSION_ITEM_INT;
a repeated request is answered again (lost item); stray or duplicate items are ignored.
Every message carries the vehicle's target_system/target_component, and only that
vehicle's answers are read (subscriptions are per system id).

Stale answers: MAVLink missions carry no transfer id (this pymavlink has no ``opaque_id``),
so an ACK is taken only once this transfer's last item was requested, and requests only in
order; the one exception is a refusal of the count itself (NO_SPACE, UNSUPPORTED, DENIED),
which fails the upload at once. A delayed ACK of an earlier transfer can then be mistaken
for this one's only when it arrives after that last request: after a restart the earlier
transfer had the same items, so the vehicle holds this mission either way; a duplicate ACK
of an earlier, different upload would have to be delayed longer than this whole transfer
(at least one round trip per item) and is not guarded against (known limit).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from gcs.errors import LinkError, MissionRejected
from gcs.frames import degE7
from gcs.link.connection import GCS_SYSTEM_ID, Link
from gcs.mission.items import MissionItem

FIRST_TIMEOUT_S = 1.5
ITEM_TIMEOUT_S = 0.25
MAX_RETRIES = 5
UPLOAD_RESTARTS = 3
"""Times a broken-off upload is started again from MISSION_COUNT."""
DOWNLOAD_MAX_RETRIES = 15
"""Retries per step of a download. Only this side retries in a download (the vehicle just
answers requests), so one step fails when request or answer is lost: at 30 % loss each way
a try fails with p = 1 - 0.7**2 = 0.51, and the standard's 5 retries lose a step with
0.51**6 = 1.8 % (a 10-item mission fails one download in six); 15 retries: 2e-5."""
MAV_MISSION_OPERATION_CANCELLED = mavlink2.MAV_MISSION_OPERATION_CANCELLED
_COUNT_REFUSALS = (
    mavlink2.MAV_MISSION_UNSUPPORTED,
    mavlink2.MAV_MISSION_NO_SPACE,
    mavlink2.MAV_MISSION_DENIED,
)
"""MAV_MISSION_UNSUPPORTED, NO_SPACE and DENIED: a vehicle's answer to MISSION_COUNT itself,
taken at once (any other early ACK, e.g. INVALID_SEQUENCE, belongs to an earlier transfer)."""
MAV_MISSION_ACCEPTED = mavlink2.MAV_MISSION_ACCEPTED
MAV_MISSION_TYPE_MISSION = mavlink2.MAV_MISSION_TYPE_MISSION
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
    link: Link,
    sysid: int,
    items: Sequence[MissionItem],
    *,
    max_retries: int = MAX_RETRIES,
    restarts: int = UPLOAD_RESTARTS,
) -> int:
    """Upload a mission to one vehicle; returns the retries it took (restarts included).

    A transfer that breaks off (no answer after ``max_retries`` resends of one step, or the
    vehicle cancelling it after its own retries) is started again from MISSION_COUNT, at most
    ``restarts`` times: the vehicle installs a list only when it is complete, so a restart
    never leaves half a mission. Raises MissionRejected (with the MAV_MISSION_RESULT name)
    or LinkError (no answer).
    """
    if [it.seq for it in items] != list(range(len(items))):
        raise LinkError("mission items must be numbered 0..n-1 in order")
    retries = [0]  # counted in place, so a broken transfer's retries are kept
    for attempt in range(restarts + 1):
        try:
            return _upload_once(link, sysid, items, max_retries, retries)
        except _TransferBroken as exc:
            if attempt == restarts:
                raise LinkError(f"{exc} ({restarts} restarts)") from None
            retries[0] += 1
    raise AssertionError("unreachable")


class _TransferBroken(LinkError):
    """A transfer broke off (no answer, or cancelled by the vehicle): it may be restarted."""


def _upload_once(
    link: Link, sysid: int, items: Sequence[MissionItem], max_retries: int, retries: list[int]
) -> int:
    kinds = ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"]
    with link.subscribe(sysid, kinds) as sub:
        last_sent = link.mav.mission_count_encode(sysid, _TARGET_COMPONENT, len(items), 0)
        link.send(sysid, last_sent)
        timeout_s, highest, step_retries = FIRST_TIMEOUT_S, -1, 0
        while True:
            msg = sub.get(timeout_s)
            if msg is None:  # resend what the vehicle has not answered yet, on every timeout
                step_retries, retries[0] = step_retries + 1, retries[0] + 1
                if step_retries > max_retries:
                    what = "MISSION_COUNT" if highest < 0 else f"item {highest}"
                    raise _TransferBroken(
                        f"system id {sysid}: mission upload got no answer to {what} "
                        f"after {max_retries} retries"
                    )
                link.send(sysid, last_sent)
                continue
            if not _for_us(msg):
                continue
            if msg.get_type() == "MISSION_ACK":
                if highest < 0 and msg.type in _COUNT_REFUSALS:  # the vehicle refuses the count
                    raise MissionRejected(
                        f"system id {sysid} rejected the mission: {mission_result_name(msg.type)}"
                    )
                if highest < len(items) - 1:
                    continue  # stale: an ACK of an earlier transfer (not every item was sent)
                if msg.type == MAV_MISSION_OPERATION_CANCELLED:
                    raise _TransferBroken(f"system id {sysid} cancelled the mission upload")
                if msg.type != MAV_MISSION_ACCEPTED:
                    raise MissionRejected(
                        f"system id {sysid} rejected the mission: {mission_result_name(msg.type)}"
                    )
                return retries[0]
            if not 0 <= msg.seq < len(items) or msg.seq > highest + 1:
                continue  # stale: a request of an earlier transfer (requests come in order)
            item_msg = _item_msg(link, sysid, items[msg.seq])
            link.send(sysid, item_msg)  # a repeated request is answered again (lost item)
            if msg.seq > highest:
                highest, last_sent, step_retries = msg.seq, item_msg, 0
                timeout_s = ITEM_TIMEOUT_S


def download_mission(
    link: Link, sysid: int, *, max_retries: int = DOWNLOAD_MAX_RETRIES
) -> list[MissionItem]:
    """Download the mission a vehicle holds (more retries than an upload: see
    DOWNLOAD_MAX_RETRIES); items are matched to their request by seq, duplicates dropped."""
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
        lat_e7, lon_e7 = degE7(msg.x), degE7(msg.y)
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
