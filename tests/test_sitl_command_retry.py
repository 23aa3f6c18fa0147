"""A retransmitted MISSION_START (its COMMAND_ACK was lost) is answered, not run again: a
vehicle already climbing out of its pad delay does not go back to item 0 (found at 20 % loss,
where the restart left a vehicle pressed against its pad's edge for the rest of the flight).
A fresh MISSION_START (confirmation 0, later) still restarts the mission, as on PX4."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from gcs.frames import GeoOrigin, degE7
from gcs.link import Link
from gcs.link.commands import MAV, send_command
from gcs.link.mission_upload import upload_mission
from gcs.mission.items import (
    MAV_CMD_NAV_DELAY,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_MISSION,
    MissionItem,
)
from gcs.mission.spec import DEFAULT_ORIGIN_LLA
from sitl_sim import Fleet

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

GEO = GeoOrigin(*DEFAULT_ORIGIN_LLA)


def _at(seq: int, command: int, p_m: tuple[float, float, float]) -> MissionItem:
    lat, lon, alt = GEO.world_to_global(np.array(p_m))
    return MissionItem(seq, command, MAV_FRAME_GLOBAL_INT, lat_e7=degE7(lat), lon_e7=degE7(lon),
                       alt_m=alt)  # fmt: skip


ITEMS = [
    MissionItem(0, MAV_CMD_NAV_DELAY, MAV_FRAME_MISSION, (1.0, -1.0, -1.0, -1.0), current=True),
    _at(1, MAV.MAV_CMD_NAV_TAKEOFF, (0.0, 0.0, 2.0)),
    _at(2, MAV.MAV_CMD_NAV_WAYPOINT, (4.0, 0.0, 2.0)),
    _at(3, MAV.MAV_CMD_NAV_WAYPOINT, (8.0, 0.0, 2.0)),
]


def _start(link: Link, sysid: int, confirmation: int) -> int:
    """MISSION_START from item 0 with this confirmation; the result of its COMMAND_ACK."""
    with link.subscribe(sysid, ["COMMAND_ACK"]) as sub:
        msg = link.mav.command_long_encode(
            sysid, 1, MAV.MAV_CMD_MISSION_START, confirmation, 0, 0, 0, 0, 0, 0, 0
        )
        link.send(sysid, msg)
        deadline = time.monotonic() + 3.0
        while (left := deadline - time.monotonic()) > 0:
            ack = sub.get(left)
            if ack is not None and ack.command == MAV.MAV_CMD_MISSION_START:
                return int(ack.result)
    raise AssertionError("no COMMAND_ACK for MISSION_START")


def _reached(log: Path) -> list[int]:
    events = [json.loads(x) for x in log.read_text().splitlines()]
    return [e["seq"] for e in events if e["event"] == "item_reached"]


def test_a_retried_mission_start_does_not_restart_the_mission(tmp_path: Path) -> None:
    with Fleet(vehicles=1, speed=2, log_dir=tmp_path) as fleet:
        v = fleet.vehicles[0]
        with Link([v.pymavlink_url], GEO) as link:
            link.wait_for_vehicles([v.sysid], 30.0)
            upload_mission(link, v.sysid, ITEMS)
            send_command(link, v.sysid, MAV.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,))
            assert _start(link, v.sysid, 0) == MAV.MAV_RESULT_ACCEPTED
            v.wait_for(lambda s: s.position_world_m[2] > 0.3, 30, "the climb out of the delay")
            # the same command again, confirmation 1: the ground station's retry
            assert _start(link, v.sysid, 1) == MAV.MAV_RESULT_ACCEPTED
            v.wait_for(lambda s: s.position_world_m[0] > 2.0, 30, "the flight to item 2")
            assert _reached(v.log_path).count(0) == 1, _reached(v.log_path)
            time.sleep(0.6)  # past the duplicate window: a deliberate restart, confirmation 0
            assert _start(link, v.sysid, 0) == MAV.MAV_RESULT_ACCEPTED
            v.wait_for(lambda s: 0 in _reached(v.log_path)[1:], 30, "the restarted delay")
    assert _reached(v.log_path).count(0) == 2
