"""An outside project's SITL tests (copied into a temporary folder by
tests/test_outside_user.py and run there with ``pytest -n 4``): four MAVSDK tests that each
arm and take off their own vehicle, and one test that fails on purpose."""

from __future__ import annotations

import asyncio
import json
import os
from pathlib import Path

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync


async def take_off(url: str) -> float:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(url)
        system = await sdk.first_autopilot(15.0)
        assert system is not None
        telemetry = TelemetryAsync(system)
        await ActionAsync(system).arm()
        await ActionAsync(system).takeoff()
        for _ in range(200):
            altitude_m = (await telemetry.position()).relative_altitude_m
            if altitude_m > 1.0:
                return float(altitude_m)
            await asyncio.sleep(0.1)
    raise AssertionError("no take-off")


@pytest.mark.sitl(speed=5)
@pytest.mark.parametrize("case", range(4))
def test_takeoff(sitl_fleet, sitl_vehicle, case) -> None:  # type: ignore[no-untyped-def]
    altitude_m = asyncio.run(asyncio.wait_for(take_off(sitl_vehicle.connection_url), 60))
    assert altitude_m > 1.0
    sitl_vehicle.wait_for(lambda s: s.armed and s.position_world_m[2] > 1.0, 10, "truth")
    record = {
        "case": case,
        "worker": os.environ.get("PYTEST_XDIST_WORKER", "main"),
        "port_offset": sitl_fleet.port_offset,
    }
    Path(os.environ["SITL_CASES_OUT"], f"{case}.json").write_text(json.dumps(record))


def test_failing_test_reports_its_logs(sitl_vehicle) -> None:  # type: ignore[no-untyped-def]
    assert sitl_vehicle.armed, "fails on purpose: the vehicle is not armed"
