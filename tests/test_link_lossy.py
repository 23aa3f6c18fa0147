"""Mission uploads through a lossy relay (30 % loss each way, 10 % duplicates) to a real
sitl-sim vehicle; each result is checked over a second, clean link on the vehicle's GCS port.
And 50 uploads to two vehicles at once at 30 % loss each way with duplicates and reordering
(random delays), each checked by a download over the same lossy link."""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from fly_support import DATA
from lossy_relay import LossyRelay

from gcs.core.items import MissionItem
from gcs.frames import degE7
from gcs.link import Link, commands
from gcs.link.mission_upload import download_mission, upload_mission
from gcs.mission import load_mission
from sitl_sim import Fleet

MISSION = DATA / "fly_2v2g.toml"
UPLOADS = 4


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
        commands.hold(lossy, 1)  # commands retry through the loss too
        elapsed = time.monotonic() - t0
    assert relay.dropped > 20 and sum(retries) > 0
    print(f"{UPLOADS} uploads at 30 % loss each way: {elapsed:.1f} s, retries {retries}")


def test_fifty_uploads_at_30_percent_loss_with_duplicates_and_reordering(tmp_path: Path) -> None:
    """sitl-sim's own link impairment (30 % loss each way, 10 % duplicates, 0-60 ms delays
    that reorder), ten vehicles of the city mission at once, five uploads each: all 50 are
    accepted; each vehicle's first and last are also checked by a download over the same
    lossy link (the standard's 1.5 s first timeout dominates: concurrency keeps it short)."""
    from fly_support import ROOT

    city = ROOT / "missions" / "city_16uav.toml"
    mission = load_mission(city)
    geo = mission.world.geo_origin
    sysids = list(range(1, 11))
    per_vehicle = [5] * len(sysids)
    lat, lon, alt = geo.world_to_global((30.0, 30.0, 3.0))  # type: ignore[arg-type]
    impaired = ["--link-loss", "0.3", "--link-dup", "0.1", "--link-delay-ms", "0:60", "--seed", "9"]
    with (
        Fleet(city, speed=1, log_dir=tmp_path, extra_args=impaired, wait_armable=False) as fleet,
        Link([v.pymavlink_url for v in fleet.vehicles], geo) as link,
    ):
        link.wait_for_vehicles(sysids, 60.0)

        def uploads(sysid: int) -> list[int]:
            retries = []
            for n in range(per_vehicle[sysid - 1]):
                items = [
                    MissionItem(s, 16, lat_e7=degE7(lat) + 1000 * n + s, lon_e7=degE7(lon) + sysid,
                                alt_m=alt + 0.01 * s, current=s == 0)
                    for s in range(5)
                ]  # fmt: skip
                retries.append(upload_mission(link, sysid, items))
                if n in (0, 4):
                    got = download_mission(link, sysid)
                    assert [g.lat_e7 for g in got] == [i.lat_e7 for i in items], (sysid, n)
                    assert all(a.same_content(b) for a, b in zip(got, items, strict=True))
            return retries

        t0 = time.monotonic()
        with ThreadPoolExecutor(len(sysids)) as pool:
            results = list(pool.map(uploads, sysids))
        elapsed = time.monotonic() - t0
    assert sum(len(r) for r in results) == 50
    assert all(sum(r) > 0 for r in results)  # the loss was real
    print(
        f"50 uploads at 30 % loss, dup 10 %, delay 0-60 ms, 10 vehicles: {elapsed:.1f} s, "
        f"retries per vehicle {[sum(r) for r in results]}"
    )
