"""NAV_DELAY in sitl-sim's AUTO.MISSION (PX4 semantics): on the ground the vehicle waits on its
pad, motors idle, before its take-off; the autopilot, NMPC and plant run in lockstep."""

from __future__ import annotations

import numpy as np

from gcs.frames import GeoOrigin, degE7
from gcs.mission.spec import DEFAULT_ORIGIN_LLA, FlightSpec
from gcs.planning.deconflict.predict import FlightLegs, predict
from gcs.planning.deconflict.profile import VehicleProfile
from sitl_sim.autopilot.commander import Autopilot
from sitl_sim.autopilot.mission_items import (
    FRAME_MISSION,
    MAV_CMD_NAV_DELAY,
    MAV_MISSION_ACCEPTED,
    MissionItem,
    validate,
)
from sitl_sim.autopilot.params import ParamStore, default_definitions
from sitl_sim.dynamics.clock import Rates
from sitl_sim.dynamics.ground import GroundModel

ORIGIN = GeoOrigin(*DEFAULT_ORIGIN_LLA)


def _item(command: int, point: tuple[float, float, float], seq: int) -> MissionItem:
    lat, lon, _ = ORIGIN.world_to_global(np.array(point))
    return MissionItem(seq, 6, command, 0, 1, 0, 0, 0, 0, degE7(lat), degE7(lon), point[2])


def _delay(seconds: float) -> MissionItem:
    return MissionItem(0, FRAME_MISSION, MAV_CMD_NAV_DELAY, 0, 1, seconds, -1, -1, -1, 0, 0, 0.0)


def test_nav_delay_waits_on_the_pad_then_flies() -> None:
    from sitl_sim.dynamics.plant import Plant
    from sitl_sim.nmpc import make_solver

    assert validate(_delay(2.0)) == MAV_MISSION_ACCEPTED
    items = [_delay(2.0), _item(22, (0.0, 0.0, 1.0), 1), _item(16, (2.0, 0.0, 1.0), 2)]
    store = ParamStore(default_definitions(1, FlightSpec()))
    ap = Autopilot(store, ORIGIN, np.zeros(3), GroundModel(0.0, [(0.0, 0.0, 0.0)]))
    ap.solver_ready = True
    ap.set_mission(0.0, items)
    assert ap.start_mission(0.0, 0) == 0 and ap.arm(0.0) == 0
    solver, plant, rates = make_solver(), Plant(rate_hz=100.0), Rates()
    x, u = np.zeros(8), np.zeros(3)
    reached: dict[int, float] = {}
    heights: list[tuple[float, float]] = []
    for k in range(int(8.0 / rates.tick_s)):
        t = k * rates.tick_s
        ref = ap.control(t, 0.0, x, 20, rates.tick_s)
        u = solver.solve(x, u, ref) if ref is not None else np.zeros(3)
        for _ in range(rates.substeps):
            x = plant.step(x[None, :], u[None, :], 0.0)[0]
        ap.after_step(t + rates.tick_s, x, 0.0)
        reached.update((e.value, t) for e in ap.events if e.kind == "reached")
        ap.events.clear()
        heights.append((t, float(x[2])))
    assert ap.armed
    assert abs(reached[0] - 2.0) <= 2 * rates.tick_s  # the delay item ends after 2 s
    assert max(z for t, z in heights if t < 2.0) < 0.01  # on the pad meanwhile
    lift_s = next(t for t, z in heights if z > 0.15)
    legs = FlightLegs("A1", (0.0, 0.0, 0.0), ((2.0, 0.0, 1.0),), 1.0, 0.0, start_delay_s=2.0)
    predicted = predict(legs, VehicleProfile())
    times = np.arange(0.0, 8.0, 0.01)
    pred_lift_s = times[np.argmax(predicted.at(times)[:, 2] > 0.15)]
    assert abs(lift_s - pred_lift_s) < 0.3
    assert reached[2] - reached[0] < 6.0


def test_a_take_off_item_found_low_in_the_air_climbs_first() -> None:
    """MISSION_START again just after lift-off (PX4 restarts at item 0): the delay is held in
    the air, then the take-off item climbs to its altitude before the first waypoint; it is
    not skipped as "already flying" at a few centimetres above the pad."""
    from sitl_sim.dynamics.plant import Plant
    from sitl_sim.nmpc import make_solver

    items = [_delay(1.0), _item(22, (0.0, 0.0, 1.5), 1), _item(16, (4.0, 0.0, 1.5), 2)]
    store = ParamStore(default_definitions(1, FlightSpec()))
    ap = Autopilot(store, ORIGIN, np.zeros(3), GroundModel(0.0, [(0.0, 0.0, 0.0)]))
    ap.solver_ready = True
    ap.set_mission(0.0, items)
    assert ap.arm(0.0) == 0 and ap.start_mission(0.0, 0) == 0
    solver, plant, rates = make_solver(), Plant(rate_hz=100.0), Rates()
    x, u = np.zeros(8), np.zeros(3)
    restarted_at_m = None
    path: list[tuple[float, float]] = []
    for k in range(int(12.0 / rates.tick_s)):
        t = k * rates.tick_s
        if restarted_at_m is None and x[2] > 0.2:
            restarted_at_m = float(x[2])
            assert ap.start_mission(t, 0) == 0
        ref = ap.control(t, 0.0, x, 20, rates.tick_s)
        u = solver.solve(x, u, ref) if ref is not None else np.zeros(3)
        for _ in range(rates.substeps):
            x = plant.step(x[None, :], u[None, :], 0.0)[0]
        ap.after_step(t + rates.tick_s, x, 0.0)
        path.append((float(x[0]), float(x[2])))
    assert restarted_at_m is not None and restarted_at_m < 0.5
    assert x[0] > 3.5  # it flew on to the waypoint
    height_at_1m = next(z for px, z in path if px > 1.0)
    assert height_at_1m > 1.0, height_at_1m  # climbed first, not a slant from the pad
