"""Tests written as another team would write them: only the public API (the ``sitl_vehicle``
fixture of the installed pytest plugin, ``sitl_sim.FleetVehicle``) plus MAVSDK or pymavlink.

The two ``test_readme_*`` tests are the README's "Test your own MAVLink code" examples.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync
from pymavlink import mavutil

from sitl_sim import FleetVehicle

CASES = Path(__file__).parent / "data" / "sitl_parallel_cases.py"


# --- the README's examples ------------------------------------------------------------------
PATH = [(22, 0.0, 0.0, 2.0), (16, 4.0, 0.0, 2.0), (21, 4.0, 3.0, 0.0)]
"""(MAV_CMD, x east m, y north m, z up m): take off, a waypoint, land."""


def item_fields(vehicle: FleetVehicle, seq: int) -> tuple[float, ...]:
    """MISSION_ITEM_INT fields after seq: frame 6 (relative altitude), command, current,
    autocontinue, param1..4, lat and lon (degE7), altitude."""
    cmd, x, y, z = PATH[seq]
    lat, lon, _ = vehicle.global_at((x, y, z))
    return (6, cmd, int(seq == 0), 1, 0, 0, 0, math.nan, round(lat * 1e7), round(lon * 1e7), z)


@pytest.mark.sitl(vehicles=1, speed=10)
def test_readme_mavsdk_mission(sitl_vehicle: FleetVehicle) -> None:
    async def fly() -> None:
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as sdk:
            await sdk.add_any_connection(sitl_vehicle.connection_url)
            system = await sdk.first_autopilot(10.0)
            mission = MissionRawAsync(system)
            items = [MissionItem(seq, *item_fields(sitl_vehicle, seq), 0) for seq in range(3)]
            await mission.upload_mission(items)
            await ActionAsync(system).arm()
            await mission.start_mission()
            while not await mission.is_mission_finished():
                await asyncio.sleep(0.2)

    asyncio.run(asyncio.wait_for(fly(), 60))
    sitl_vehicle.wait_for(lambda s: not s.armed, 30, "landing")  # the simulator's ground truth
    assert math.dist(sitl_vehicle.position_world_m[:2], (4.0, 3.0)) < 0.4


@pytest.mark.sitl(vehicles=1, speed=10)
def test_readme_pymavlink_mission(sitl_vehicle: FleetVehicle) -> None:
    link = mavutil.mavlink_connection(sitl_vehicle.pymavlink_url, source_system=255)
    link.wait_heartbeat(timeout=10)
    link.mav.mission_count_send(1, 1, len(PATH))
    for _ in PATH:
        seq = link.recv_match(type="MISSION_REQUEST_INT", blocking=True, timeout=5).seq
        link.mav.mission_item_int_send(1, 1, seq, *item_fields(sitl_vehicle, seq))
    assert link.recv_match(type="MISSION_ACK", blocking=True, timeout=5).type == 0  # accepted
    link.arducopter_arm()
    link.mav.command_long_send(1, 1, 300, 0, 0, 0, 0, 0, 0, 0, 0)  # MAV_CMD_MISSION_START
    sitl_vehicle.wait_for(lambda s: s.in_air, 10, "take-off")
    sitl_vehicle.wait_for(lambda s: not s.armed, 60, "landing")
    assert math.dist(sitl_vehicle.position_world_m[:2], (4.0, 3.0)) < 0.4
    link.close()


# --- the same kind of test, four in parallel under pytest-xdist -----------------------------
def test_four_outside_tests_in_parallel_under_xdist(tmp_path: Path) -> None:
    """pytest -n 4 on a fresh project (only the installed plugin): four MAVSDK tests pass on
    four fleets with four different port blocks, and a failing test's report names the
    vehicle's log and tlog (in the terminal and in the JUnit XML)."""
    shutil.copy(CASES, tmp_path / "test_cases.py")
    out = tmp_path / "out"
    out.mkdir()
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-n", "4", "-p", "no:cacheprovider", "-q",
         "--junitxml", str(tmp_path / "junit.xml"), "test_cases.py"],
        cwd=tmp_path, capture_output=True, text=True, timeout=240,
        env={**os.environ, "SITL_CASES_OUT": str(out)},
    )  # fmt: skip
    assert "1 failed, 4 passed" in proc.stdout, proc.stdout[-3000:] + proc.stderr[-2000:]
    records = [json.loads(p.read_text()) for p in sorted(out.glob("*.json"))]
    assert len(records) == 4
    assert len({r["port_offset"] for r in records}) == 4  # no two fleets shared ports
    assert len({r["worker"] for r in records}) > 1  # really in parallel
    assert all(r["port_offset"] != 0 for r in records)  # PX4 SITL's own block stays free
    assert "sitl-sim logs" in proc.stdout and "sitl_tlog_1" in proc.stdout
    props = {
        p.get("name"): p.get("value")
        for case in ET.parse(tmp_path / "junit.xml").getroot().iter("testcase")
        if case.get("name") == "test_failing_test_reports_its_logs"
        for p in case.iter("property")
    }
    assert Path(props["sitl_tlog_1"]).name == "vehicle-1.tlog"
    assert Path(props["sitl_tlog_1"]).stat().st_size > 0
    assert Path(props["sitl_log_1"]).is_file()
