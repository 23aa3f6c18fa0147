"""MAVSDK 4 (a client nobody here wrote) flies two sitl-sim vehicles over loopback UDP
(the simulator comes from the ``sitl_fleet`` fixture of sitl_sim's pytest plugin)."""

from __future__ import annotations

import asyncio
import math

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync
from mavsdk.plugins.offboard import PositionNedYaw

from gcs.frames import GeoOrigin, degE7
from gcs.mission.spec import DEFAULT_ORIGIN_LLA
from sitl_sim import Fleet

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

ORIGIN = GeoOrigin(*DEFAULT_ORIGIN_LLA)
STARTS = [(0.0, 0.0, 0.0), (4.0, 0.0, 0.0)]
SPEED = 5


def mission_items(points: list[tuple[float, float, float]]) -> list[MissionItem]:
    """Take-off, waypoints, land at the last point (relative altitudes, frame 6)."""
    items = []
    for seq, p in enumerate(points):
        lat, lon, _ = ORIGIN.world_to_global(p)
        command = 22 if seq == 0 else (21 if seq == len(points) - 1 else 16)
        items.append(
            MissionItem(
                seq,
                6,
                command,
                int(seq == 0),
                1,
                0.0,
                0.0,
                0.0,
                math.nan,
                degE7(lat),
                degE7(lon),
                float(p[2]),
                0,
            )
        )
    return items


async def wait_for(predicate, timeout_s: float, what: str) -> None:  # type: ignore[no-untyped-def]
    deadline = asyncio.get_running_loop().time() + timeout_s
    while asyncio.get_running_loop().time() < deadline:
        if await predicate():
            return
        await asyncio.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


async def fly(fleet: Fleet) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        for vehicle in fleet.vehicles:
            await mavsdk.add_any_connection(vehicle.connection_url)
        await wait_for(lambda: _count(mavsdk), 15, "two systems")
        systems = {await s.get_system_id(): s for s in await mavsdk.get_systems()}
        assert sorted(systems) == [1, 2]
        tel = {k: TelemetryAsync(s) for k, s in systems.items()}
        act = {k: ActionAsync(s) for k, s in systems.items()}
        for k in (1, 2):
            await wait_for(lambda k=k: _has_position(tel[k]), 10, "a position")
            pos = await tel[k].position()
            home_lat, home_lon, _ = ORIGIN.world_to_global(STARTS[k - 1])
            assert abs(pos.latitude_deg - home_lat) < 1e-6
            assert abs(pos.longitude_deg - home_lon) < 1e-6
            att = await tel[k].attitude_euler()
            assert abs(att.roll_deg) < 1 and abs(att.pitch_deg) < 1
            assert await tel[k].armed() is False
            assert await tel[k].flight_mode() == FlightMode.HOLD
            assert (await tel[k].battery()).remaining_percent > 90
        # vehicle 1: arm, take off, offboard position setpoint
        await act[1].arm()
        await asyncio.sleep(0.5)
        assert await tel[2].armed() is False  # the arm reached vehicle 1 only
        await act[1].takeoff()
        await wait_for(lambda: _alt_above(tel[1], 0.8), 20, "take-off")
        offboard = OffboardAsync(systems[1])
        target_ned = (1.0, 1.0, -1.5)
        await offboard.set_position_ned(PositionNedYaw(*target_ned, 0.0))
        await offboard.start()
        await wait_for(lambda: _mode_is(tel[1], FlightMode.OFFBOARD), 5, "offboard mode")
        await wait_for(lambda: _near_ned(tel[1], target_ned, 0.2), 30, "offboard setpoint")
        await offboard.stop()
        # both: a different mission each, uploaded, downloaded, flown
        plans = {
            1: [(1.0, 1.0, 1.5), (3.0, 1.0, 1.5), (3.0, 3.0, 0.0)],
            2: [(4.0, 0.0, 1.0), (6.0, 2.0, 1.5), (6.0, -1.0, 0.0)],
        }
        missions = {k: MissionRawAsync(systems[k]) for k in (1, 2)}
        for k in (1, 2):
            await missions[k].upload_mission(mission_items(plans[k]))
        for k in (1, 2):
            got = await missions[k].download_mission()
            want = mission_items(plans[k])
            assert [(i.command, i.x, i.y) for i in got] == [(i.command, i.x, i.y) for i in want]
        await act[2].arm()
        for k in (1, 2):
            await missions[k].start_mission()
        for k in (1, 2):
            await wait_for(lambda k=k: missions[k].is_mission_finished(), 60, f"mission {k}")
            await wait_for(lambda k=k: _disarmed(tel[k]), 20, f"landing {k}")
        for k in (1, 2):
            last = plans[k][-1]
            pv = await tel[k].position_velocity_ned()
            east, north = pv.position.east_m, pv.position.north_m
            assert math.hypot(east - last[0], north - last[1]) < 0.4


async def _has_position(tel: TelemetryAsync) -> bool:
    """Position and battery have both arrived (each stream has its own rate)."""
    position_ok = math.isfinite((await tel.position()).latitude_deg)
    return position_ok and math.isfinite((await tel.battery()).remaining_percent)


async def _count(mavsdk: Mavsdk) -> bool:
    return await mavsdk.system_count() >= 2


async def _alt_above(tel: TelemetryAsync, alt_m: float) -> bool:
    return (await tel.position()).relative_altitude_m > alt_m


async def _mode_is(tel: TelemetryAsync, mode: FlightMode) -> bool:
    return await tel.flight_mode() == mode


async def _disarmed(tel: TelemetryAsync) -> bool:
    return not await tel.armed()


async def _near_ned(tel: TelemetryAsync, ned: tuple[float, float, float], tol_m: float) -> bool:
    p = (await tel.position_velocity_ned()).position
    return math.dist((p.north_m, p.east_m, p.down_m), ned) < tol_m


@pytest.mark.sitl(vehicles=2, start_m=STARTS, speed=SPEED)
def test_mavsdk_flies_two_vehicles(sitl_fleet: Fleet) -> None:
    asyncio.run(asyncio.wait_for(fly(sitl_fleet), 180))
    assert sitl_fleet.alive()
