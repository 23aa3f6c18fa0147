"""Pure parts of gcs fly: goal watch, distance to go, clearance and separation (hand values)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.core.mission_build import build_vehicle_mission, distance_to_go_m
from gcs.core.monitor import VehicleRun
from gcs.frames import GeoOrigin
from gcs.link.vehicle_state import TrackSample, VehicleSnapshot
from gcs.mission.spec import Agent, Box, FlightSpec, WorldSpec
from gcs.planning.plan_types import PathPlan
from gcs.planning.world import VoxelWorld
from gcs.report.flight import FlownTrack, min_clearance_m, min_separation_m

GEO = GeoOrigin(65.6177, 22.1370, 10.0)
PATH = PathPlan("A1", "T1", 10.0, (), ((0.2, 0.2, 0.2), (2.2, 0.2, 1.0), (4.2, 0.2, 1.0)), 4.0, 1.0)


def _mission() -> object:
    return build_vehicle_mission(PATH, (0.0, 0.0, 0.0), (4.0, 0.0, 1.0), FlightSpec(), GEO)


def test_mission_items_take_off_fly_and_land_at_the_exact_goal() -> None:
    m = build_vehicle_mission(PATH, (0.0, 0.0, 0.0), (4.0, 0.0, 1.0), FlightSpec(), GEO)
    assert [it.command for it in m.items] == [22, 16, 16, 21]
    assert m.goal_seq == 2 and m.land_seq == 3
    assert m.route_m[0] == (0.0, 0.0, 1.0) and m.route_m[m.goal_seq] == (4.0, 0.0, 1.0)
    back = GEO.global_to_world(m.items[2].lat_e7 / 1e7, m.items[2].lon_e7 / 1e7, m.items[2].alt_m)
    assert back == pytest.approx([4.0, 0.0, 1.0], abs=0.02)  # degE7 is about 1 cm
    # distance to go: to the current target, then along the rest of the route
    assert distance_to_go_m(m, (1.2, 0.2, 1.0), 1) == pytest.approx(
        1.0 + math.dist((2.2, 0.2, 1.0), (4.0, 0.0, 1.0))
    )


def _snap(seq: int, landed: str = "IN_AIR", armed: bool = True) -> VehicleSnapshot:
    return VehicleSnapshot(
        sysid=1,
        armed=armed,
        landed_state=landed,
        mission_seq=seq,
        heartbeats=1,
        last_heartbeat_s=100.0,
        p_world_m=(0.0, 0.0, 0.0),
    )


def test_goal_counts_only_at_the_goal_item_and_before_landing() -> None:
    run = VehicleRun(Agent("A1", (0.0, 0.0, 0.0)), 1, mission=_mission())  # type: ignore[arg-type]
    run.started_wall_s = 0.0
    near = (3.8, 0.0, 1.0)
    events = run.update(_snap(1), [TrackSample(1.0, 1.0, near, 1)], 0.4, 3.0, 100.5)
    assert not run.goal_reached and not events  # close, but still flying to item 1
    events = run.update(_snap(2), [TrackSample(2.0, 2.0, (3.5, 0.0, 1.0), 2)], 0.4, 3.0, 100.5)
    assert not run.goal_reached and run.goal_distance_m == pytest.approx(0.5)
    events = run.update(_snap(2), [TrackSample(3.0, 3.0, near, 2)], 0.4, 3.0, 100.5)
    assert run.goal_reached and [e.kind for e in events] == ["goal_reached"]
    assert run.distance_to_go == 0.0
    run.update(_snap(3, "ON_GROUND", armed=False), [], 0.4, 3.0, 100.5)
    assert run.landed and run.finished
    lost = run.update(_snap(3, "ON_GROUND", armed=False), [], 0.4, 3.0, 104.0)
    assert [e.kind for e in lost] == ["vehicle_lost"] and run.lost


def test_clearance_is_from_the_body_surface_to_the_nearest_voxel_surface() -> None:
    """The simulator's crash geometry (closed cube, closest point), not voxel centres."""
    spec = WorldSpec(
        (0.0, 0.0, 0.0), (4.0, 4.0, 2.0), 0.4, obstacles=(Box((1.7, 1.7, 0.0), (2.1, 2.1, 2.0)),)
    )
    world = VoxelWorld.from_spec(spec)
    # the box holds the voxel centres x, y in {1.8} (and 2.2 > 2.1 is outside): one column,
    # the closed cubes x, y in [1.6, 2.0]; 0.8 m from (1.8, 0.8) to the face y = 1.6
    d = min_clearance_m(world, np.array([[1.8, 0.8, 1.0], [3.8, 3.8, 1.0]]))
    assert d == pytest.approx(0.8)
    assert min_clearance_m(world, np.array([[1.8, 0.8, 1.0]]), 0.15) == pytest.approx(0.65)
    # to the cube's edge (closest point), not to its centre: (2.3, 2.3) is 0.3 m per axis off
    corner = min_clearance_m(world, np.array([[2.3, 2.3, 1.0]]))
    assert corner == pytest.approx(0.3 * math.sqrt(2.0))


def test_separation_of_two_crossing_tracks() -> None:
    t = np.linspace(0.0, 10.0, 101)
    a = FlownTrack("A", t, np.stack([t - 5.0, np.zeros_like(t), np.ones_like(t)], axis=1))
    b = FlownTrack("B", t, np.stack([np.zeros_like(t), t - 5.0, 1.5 * np.ones_like(t)], axis=1))
    assert min_separation_m(a, (-5.0, 0.0, 0.0), b, (0.0, -5.0, 0.0)) == pytest.approx(
        0.5, abs=1e-6
    )
    still = FlownTrack("C", t, np.tile([9.0, 9.0, 0.0], (len(t), 1)))
    assert min_separation_m(still, (9.0, 9.0, 0.0), still, (9.0, 9.0, 0.0)) == math.inf
