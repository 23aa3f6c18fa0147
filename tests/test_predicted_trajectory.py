"""The vehicles' own predicted trajectories (TRAJECTORY_REPRESENTATION_WAYPOINTS, issue 13):
the link turns them into world points through the vehicle's HOME_POSITION (its local frame
may start anywhere), the TUI's map draws them as dots under the vehicle, and a stale or
quiet vehicle's prediction is not drawn."""

from __future__ import annotations

import asyncio
import json
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2
from test_tui_snapshot import MISSION, PLAN_JSON, fixed_vehicles, plan_from_json

from gcs.frames import GeoOrigin, world_to_ned
from gcs.link.vehicle_state import VehicleState
from gcs.mission.spec import load_mission
from gcs.tui.app import GcsApp
from gcs.tui.controller import map_model_of
from gcs.tui.messages import MissionLoaded, PlanReady, Telemetry
from gcs.tui.widgets.map_render import PREDICTED_GLYPH
from gcs.tui.widgets.map_view import MapView
from sitl_sim.mavlink.telemetry import trajectory_waypoints

GEO = GeoOrigin(lat_deg=65.617, lon_deg=22.139, alt_m=10.0)
PREDICTED_M = np.array([[1.0, 2.0, 1.5], [1.4, 2.2, 1.6], [1.8, 2.4, 1.7], [2.2, 2.6, 1.8],
                        [2.6, 2.8, 1.9], [3.0, 3.0, 2.0]])  # fmt: skip


def _decoded(mav: Any, msg: Any) -> Any:
    return mav.decode(bytearray(msg.pack(mav)))


def _home(mav: Any, home_world_m: tuple[float, float, float], local_ned_m: list[float]) -> Any:
    lat, lon, alt = GEO.world_to_global(np.array(home_world_m))
    msg = mav.home_position_encode(
        round(lat * 1e7), round(lon * 1e7), round(alt * 1000), *local_ned_m,
        [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0,
    )  # fmt: skip
    return _decoded(mav, msg)


def test_world_points_from_a_local_frame_at_the_world_origin() -> None:
    """sitl-sim's local NED frame is the world's: home (3, -2, 0) is at local (-2, 3, 0)."""
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    state = VehicleState(1, GEO)
    traj = _decoded(mav, trajectory_waypoints(mav, 1_000_000, PREDICTED_M))
    state.apply(traj, now_s=5.0)
    assert state.snapshot().predicted_world_m == (), "no home yet: the frame is not known"
    state.apply(_home(mav, (3.0, -2.0, 0.0), list(world_to_ned(np.array([3.0, -2.0, 0.0])))))
    state.apply(traj, now_s=6.0)
    snap = state.snapshot()
    assert len(snap.predicted_world_m) == 5  # the message carries 5, first and last included
    want = PREDICTED_M[[0, 1, 2, 4, 5]]
    np.testing.assert_allclose(snap.predicted_world_m, want, atol=0.02)
    assert snap.prediction_age_s(now_s=7.0) == pytest.approx(1.0)


def test_world_points_from_a_local_frame_at_home() -> None:
    """PX4's local frame starts at its EKF origin (here its home, 3 m east of the world
    origin): the same world trajectory, given relative to home, comes out the same."""
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    state = VehicleState(1, GEO)
    home = np.array([3.0, 0.0, 0.0])
    state.apply(_home(mav, (3.0, 0.0, 0.0), [0.0, 0.0, 0.0]))
    traj = trajectory_waypoints(mav, 1_000_000, PREDICTED_M - home)  # relative to home
    state.apply(_decoded(mav, traj), now_s=1.0)
    np.testing.assert_allclose(
        state.snapshot().predicted_world_m, PREDICTED_M[[0, 1, 2, 4, 5]], atol=0.02
    )


def test_a_short_prediction_and_another_component_are_handled() -> None:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    state = VehicleState(1, GEO)
    state.apply(_home(mav, (0.0, 0.0, 0.0), [0.0, 0.0, 0.0]))
    state.apply(_decoded(mav, trajectory_waypoints(mav, 1, PREDICTED_M[:2])))
    assert len(state.snapshot().predicted_world_m) == 2  # NaN slots dropped
    camera = mavlink2.MAVLink(None, srcSystem=1, srcComponent=100)
    state.apply(_decoded(camera, trajectory_waypoints(camera, 2, PREDICTED_M + 50.0)))
    assert len(state.snapshot().predicted_world_m) == 2, "only the autopilot's prediction"


async def _map_dots(predicted: tuple[tuple[float, float, float], ...], quiet: bool) -> int:
    plan = plan_from_json(json.loads(PLAN_JSON.read_text()))
    app = GcsApp(None, None, clock=lambda: "12:00:00")
    vehicles = list(fixed_vehicles(plan))
    vehicles[0] = replace(vehicles[0], predicted_m=predicted, link_age_s=9.0 if quiet else 0.1)
    async with app.run_test(size=(160, 48)) as pilot:
        mission = load_mission(MISSION)
        app.post_message(MissionLoaded(mission, map_model_of(mission)))
        app.post_message(PlanReady(plan, "sum"))
        app.post_message(Telemetry(tuple(vehicles)))
        await pilot.pause(0.3)
        view = app.query_one(MapView)
        return sum(view.render_line(y).text.count(PREDICTED_GLYPH) for y in range(view.size.height))


@pytest.mark.parametrize("quiet", [False, True], ids=["fresh", "quiet"])
def test_the_map_draws_the_prediction_under_the_vehicle(quiet: bool) -> None:
    plan = plan_from_json(json.loads(PLAN_JSON.read_text()))
    waypoints = plan.paths[plan.agents[0]].waypoints_m
    x, y, z = waypoints[len(waypoints) // 2]  # where fixed_vehicles puts the first vehicle
    # a straight 4 m ahead to the east in 5 points (the first is where the vehicle is)
    predicted = tuple((x + k * 1.0, y, z) for k in range(5))
    assert asyncio.run(_map_dots((), quiet)) == 0
    dots = asyncio.run(_map_dots(predicted, quiet))
    assert dots == (0 if quiet else 4), dots
