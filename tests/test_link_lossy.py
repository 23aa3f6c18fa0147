"""Mission uploads and commands through a lossy relay (30 % loss each way, 10 % duplicates) to
a real sitl-sim vehicle; each upload is checked over a second, clean link on the vehicle's GCS
port; every hold succeeds, answered by its ACK or (its ACKs lost) by a heartbeat in the
mode, and the vehicle's tlog shows them arriving. (The 50 uploads at 30 % loss with
duplicates and reordering are in test_sitl_faults.py.)"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from fly_support import DATA, tlog_messages
from lossy_relay import LossyRelay

from gcs.frames import degE7
from gcs.link import Link, commands
from gcs.link.mission_upload import download_mission, upload_mission
from gcs.mission.items import MissionItem
from gcs.mission.spec import load_mission
from sitl_sim import Fleet

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

MISSION = DATA / "fly_2v2g.toml"
UPLOADS = 4
HOLDS = 12
"""At 30 % loss each way a command's first try fails about half the time."""
MAV_CMD_DO_SET_MODE = 176


def test_uploads_survive_30_percent_loss_each_way(tmp_path: Path) -> None:
    mission = load_mission(MISSION)
    geo = mission.world.geo_origin
    lat, lon, alt = geo.world_to_global((-2.2, -2.6, 1.0))  # type: ignore[arg-type]
    with (
        Fleet(MISSION, speed=10, log_dir=tmp_path, wait_armable=False) as fleet,
        # the relay holds vehicle 1's API port 14540 + K; the client listens 50 ports up
        LossyRelay(
            fleet.vehicles[0].api_port,
            fleet.vehicles[0].listen_port,
            fleet.vehicles[0].api_port + 50,
            loss=0.3,
            dup=0.1,
            seed=7,
        ) as relay,  # fmt: skip
        Link([f"udpin:127.0.0.1:{fleet.vehicles[0].api_port + 50}"], geo) as lossy,
        Link([fleet.vehicles[0].gcs_pymavlink_url], geo) as clean,
    ):
        lossy.wait_for_vehicles([1], 60.0)
        clean.wait_for_vehicles([1], 10.0)
        retries = []
        t0 = time.monotonic()
        for n in range(UPLOADS):
            items = [
                MissionItem(s, 16, lat_e7=degE7(lat) + 100 * n + s, lon_e7=degE7(lon),
                            alt_m=alt + 0.01 * s, current=s == 0)
                for s in range(8)
            ]  # fmt: skip
            retries.append(upload_mission(lossy, 1, items))
            got = download_mission(clean, 1)
            assert len(got) == len(items)
            assert all(a.same_content(b) for a, b in zip(got, items, strict=True)), n
        elapsed = time.monotonic() - t0
        for _ in range(HOLDS):  # commands retry through the loss too: every one succeeds
            commands.hold(lossy, 1)
    assert relay.dropped > 20 and sum(retries) > 0
    # the vehicle's own tlog shows the holds arriving (a try the relay dropped is not in it;
    # one whose ACK it dropped is sent again, unless a heartbeat showed the mode first)
    tries = [m.confirmation for m in tlog_messages(fleet.vehicles[0].tlog_path)
             if m.get_type() == "COMMAND_LONG" and m.command == MAV_CMD_DO_SET_MODE]  # fmt: skip
    assert tries, "no hold reached the vehicle"
    print(f"{UPLOADS} uploads at 30 % loss each way: {elapsed:.1f} s, retries {retries}")
