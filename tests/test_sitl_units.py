"""Pure parts of the simulator, without sockets: modes, rates, parameters, mission items,
crash geometry, ground model, and the autopilot flying a mission on the real plant/NMPC."""

from __future__ import annotations

import dataclasses
import math
import struct

import numpy as np
import pytest

from gcs.frames import GeoOrigin, degE7
from gcs.mission.spec import DEFAULT_ORIGIN_LLA, Box, FlightSpec, WorldSpec
from gcs.planning.world import VoxelWorld
from sitl_sim.autopilot.commander import LANDED_ON_GROUND, Autopilot
from sitl_sim.autopilot.mission_items import (
    MAV_MISSION_ACCEPTED,
    MAV_MISSION_INVALID_PARAM5_X,
    MAV_MISSION_UNSUPPORTED,
    MAV_MISSION_UNSUPPORTED_FRAME,
    MissionItem,
    validate,
)
from sitl_sim.autopilot.modes import FlightMode, decode_custom_mode
from sitl_sim.autopilot.params import ParamStore, decode_value, default_definitions, encode_value
from sitl_sim.dynamics.clock import Rates
from sitl_sim.dynamics.crash_check import CrashChecker
from sitl_sim.dynamics.ground import GroundModel
from sitl_sim.errors import RateMismatchError
from sitl_sim.mavlink.telemetry import StreamScheduler

ORIGIN = GeoOrigin(*DEFAULT_ORIGIN_LLA)


def test_px4_custom_modes() -> None:
    assert FlightMode.MISSION.custom_mode == 0x04040000
    assert FlightMode.OFFBOARD.custom_mode == 0x00060000
    assert FlightMode.HOLD.custom_mode == (4 << 16) | (3 << 24)
    assert decode_custom_mode(FlightMode.RTL.custom_mode) == (4, 5)


def test_rates_must_divide() -> None:
    assert Rates().substeps == 5
    with pytest.raises(RateMismatchError):
        Rates(plant_hz=150.0, control_hz=20.0)
    with pytest.raises(RateMismatchError):
        StreamScheduler(Rates(), {30: 15.0})  # 15 Hz is not a whole number of 20 Hz ticks
    sched = StreamScheduler(Rates(), {30: 5.0, 0: 1.0})
    assert sum(30 in sched.due(k) for k in range(20)) == 5
    assert sched.set_interval(30, 1e6) and sum(30 in sched.due(k) for k in range(40)) == 2
    assert sched.set_interval(30, -1) and not any(30 in sched.due(k) for k in range(40))
    assert not sched.set_interval(999, 0)


def test_params_bytewise_int32_and_bounds() -> None:
    assert struct.unpack("<i", struct.pack("<f", encode_value(12345, True)))[0] == 12345
    assert decode_value(encode_value(-7, True), 6) == -7
    store = ParamStore(default_definitions(3, FlightSpec()))
    idx = store.index_of["MPC_XY_CRUISE"]
    assert store.set(idx, math.nan) is not None
    assert store.set(idx, 1e9) is not None
    assert store.set(idx, 2.5) is None and store.get("MPC_XY_CRUISE") == 2.5
    assert store.set(store.index_of["MAV_SYS_ID"], 9) is not None  # read-only


def _item(command: int, frame: int, point: tuple[float, float, float], seq: int = 0) -> MissionItem:
    lat, lon, _ = ORIGIN.world_to_global(np.array(point))
    return MissionItem(seq, frame, command, 0, 1, 0, 0, 0, 0, degE7(lat), degE7(lon), point[2])


def test_mission_item_validation() -> None:
    assert validate(_item(16, 6, (1.0, 2.0, 3.0))) == MAV_MISSION_ACCEPTED
    assert validate(_item(16, 1, (1.0, 2.0, 3.0))) == MAV_MISSION_UNSUPPORTED_FRAME
    assert validate(_item(31000, 6, (1.0, 2.0, 3.0))) == MAV_MISSION_UNSUPPORTED
    assert validate(_item(20, 2, (0.0, 0.0, 0.0))) == MAV_MISSION_ACCEPTED  # RTL, no position
    bad = MissionItem(0, 6, 16, 0, 1, 0, 0, 0, 0, 950_000_000, 0, 2.0)
    assert validate(bad) == MAV_MISSION_INVALID_PARAM5_X


def test_crash_sphere_against_voxels() -> None:
    wall = Box((2.0, 0.0, 0.0), (2.5, 4.0, 1.0))  # occupies the voxels x 2.0..2.5, z 0..1
    spec = WorldSpec((0.0, 0.0, 0.0), (4.0, 4.0, 2.0), 0.5, obstacles=(wall,))
    checker = CrashChecker(VoxelWorld.from_spec(spec), body_radius_m=0.15)
    assert checker.touched_voxel(np.array([1.90, 1.0, 0.5]), 0.0) is not None
    assert checker.touched_voxel(np.array([1.80, 1.0, 0.5]), 0.0) is None
    assert checker.touched_voxel(np.array([2.60, 1.0, 0.5]), 0.0) is not None
    assert checker.touched_voxel(np.array([2.70, 1.0, 0.5]), 0.0) is None
    assert checker.touched_voxel(np.array([2.25, 1.0, 1.1]), 0.0) is not None
    assert checker.touched_voxel(np.array([2.25, 1.0, 1.1]), 1.0) is None  # standing on it


def test_ground_model_pads() -> None:
    ground = GroundModel(-1.0, [(0.0, 0.0, 0.5)])
    assert ground.height_m(0.2, 0.2) == 0.5
    assert ground.height_m(2.0, 0.0) == -1.0


def _fly(
    items: list[MissionItem], ticks: int = 1200
) -> tuple[Autopilot, np.ndarray, list[tuple[int, float]]]:
    """Run the autopilot, the NMPC and the plant in lockstep; (autopilot, state, reached)."""
    from sitl_sim.dynamics.plant import Plant
    from sitl_sim.nmpc import make_solver

    store = ParamStore(default_definitions(1, FlightSpec()))
    ap = Autopilot(store, ORIGIN, np.zeros(3), GroundModel(0.0, [(0.0, 0.0, 0.0)]))
    ap.solver_ready = True
    ap.set_mission(0.0, items)
    assert ap.start_mission(0.0, 0) == 0 and ap.arm(0.0) == 0
    solver, plant, rates = make_solver(), Plant(rate_hz=100.0), Rates()
    x, u = np.zeros(8), np.zeros(3)
    reached: list[tuple[int, float]] = []
    for k in range(ticks):
        t = k * rates.tick_s
        ref = ap.control(t, 0.0, x, 20, rates.tick_s)
        u = solver.solve(x, u, ref) if ref is not None else np.zeros(3)
        for _ in range(rates.substeps):
            x = plant.step(x[None, :], u[None, :], 0.0)[0]
        ap.after_step(t + rates.tick_s, x, 0.0)
        reached += [(e.value, t) for e in ap.events if e.kind == "reached"]
        ap.events.clear()
        if not ap.armed:
            break
    return ap, x, reached


def test_autopilot_flies_a_mission_on_the_plant() -> None:
    points = [(0.0, 0.0, 1.0), (2.0, 0.0, 1.0), (2.0, 1.0, 0.0)]
    items = [_item(c, 6, p, s) for s, (c, p) in enumerate(zip((22, 16, 21), points, strict=True))]
    ap, x, reached = _fly(items)
    assert [seq for seq, _ in reached] == [0, 1, 2]
    assert ap.landed_state == LANDED_ON_GROUND and not ap.armed
    assert math.hypot(x[0] - 2.0, x[1] - 1.0) < 0.15 and abs(x[2]) < 0.01


def test_waypoint_hold_time() -> None:
    take_off = _item(22, 6, (0.0, 0.0, 1.0), 0)
    hold = _item(16, 6, (0.0, 0.0, 1.0), 1)
    hold = dataclasses.replace(hold, param1=3.0)  # hold 3 s at the waypoint
    _, _, reached = _fly([take_off, hold], ticks=200)
    times = dict(reached)
    assert times[1] - times[0] >= 3.0
