"""The geofence in process: box geometry, the braking predictor, and the autopilot's
refusals and breach actions (sitl_sim.autopilot.geofence, sitl_sim.autopilot.fence_guard)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.frames import GeoOrigin, degE7
from gcs.mission.spec import DEFAULT_ORIGIN_LLA, FlightSpec
from sitl_sim.autopilot.codes import LANDED_IN_AIR
from sitl_sim.autopilot.commander import MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED, Autopilot
from sitl_sim.autopilot.geofence import FLOOR_TOLERANCE_M, BoxFence, predicted_stop_m
from sitl_sim.autopilot.mission_items import MissionItem
from sitl_sim.autopilot.modes import FlightMode
from sitl_sim.autopilot.params import ParamStore, default_definitions
from sitl_sim.dynamics.ground import GroundModel

ORIGIN = GeoOrigin(*DEFAULT_ORIGIN_LLA)
FENCE = BoxFence.from_world((-6.0, -6.0, 0.0), (6.0, 6.0, 4.0), 0.15)


def _autopilot(fence: BoxFence | None, gf_action: int = 2) -> Autopilot:
    params = ParamStore(default_definitions(1, FlightSpec()))
    assert params.set(params.index_of["GF_ACTION"], gf_action) is None
    ap = Autopilot(params, ORIGIN, np.zeros(3), GroundModel(0.0, [(0.0, 0.0, 0.0)]))
    ap.fence.box = fence
    ap.solver_ready = True
    return ap


def _flying(ap: Autopilot, p_m: tuple[float, float, float]) -> None:
    assert ap.arm(0.0) == MAV_RESULT_ACCEPTED
    ap.landed_state = LANDED_IN_AIR
    x = np.zeros(8)
    x[0:3] = p_m
    ap.control(0.0, 0.0, x, 5, 0.05)
    ap.events.clear()


def _state(p_m: tuple[float, float, float], v_mps: tuple[float, float, float]) -> np.ndarray:
    x = np.zeros(8)
    x[0:3], x[3:6] = p_m, v_mps
    return x


def test_the_box_is_the_world_less_the_body_radius_with_the_floor_tolerated() -> None:
    assert FENCE.lo_m == pytest.approx((-5.85, -5.85, -FLOOR_TOLERANCE_M))
    assert FENCE.hi_m == pytest.approx((5.85, 5.85, 3.85))
    assert FENCE.contains(np.array([0.0, 0.0, 0.0]))  # standing on the floor
    assert FENCE.contains(np.array([5.85, -5.85, 3.85]))  # the faces are inside
    assert "above the top" in str(FENCE.violation(np.array([0.0, 0.0, 10_000.0])))
    assert "x beyond" in str(FENCE.violation(np.array([500.0, 0.0, 1.0])))
    assert "y beyond" in str(FENCE.violation(np.array([0.0, -6.0, 1.0])))
    assert FENCE.violation(np.array([math.nan, 0.0, 1.0])) == "x not finite"
    assert FENCE.clamp(np.array([500.0, -1.0, 9.0])).tolist() == pytest.approx([5.85, -1.0, 3.85])


def test_the_predictor_adds_the_braking_distance_along_the_velocity() -> None:
    p = np.array([1.0, 2.0, 3.0])
    assert predicted_stop_m(p, np.zeros(3), 1.0).tolist() == [1.0, 2.0, 3.0]
    # 2 m/s east braking at 1 m/s^2: v^2 / (2 a) = 2 m ahead
    assert predicted_stop_m(p, np.array([2.0, 0.0, 0.0]), 1.0).tolist() == pytest.approx(
        [3.0, 2.0, 3.0]
    )
    assert predicted_stop_m(p, np.array([0.0, -2.0, 0.0]), 2.0)[1] == pytest.approx(1.0)


def test_targets_outside_are_refused_only_with_a_refusing_action() -> None:
    ap = _autopilot(FENCE)
    _flying(ap, (0.0, 0.0, 1.0))
    assert ap.takeoff(0.0, 10_000.0) == MAV_RESULT_DENIED
    assert ap.events[-1].text.startswith("Takeoff denied: outside geofence")
    assert ap.takeoff(0.0, 2.0) == MAV_RESULT_ACCEPTED
    assert ap.reposition(0.0, np.array([500.0, 0.0, 1.0])) == MAV_RESULT_DENIED
    assert ap.reposition(0.0, np.array([5.0, 0.0, 1.0])) == MAV_RESULT_ACCEPTED
    for action in (0, 1):  # none and warning allow them, as PX4's geofence_allows_position
        ap = _autopilot(FENCE, action)
        _flying(ap, (0.0, 0.0, 1.0))
        assert ap.takeoff(0.0, 10_000.0) == MAV_RESULT_ACCEPTED


def test_without_a_world_only_the_sanity_cap_applies() -> None:
    ap = _autopilot(None)
    _flying(ap, (0.0, 0.0, 1.0))
    assert ap.takeoff(0.0, 500.0) == MAV_RESULT_ACCEPTED
    assert ap.takeoff(0.0, 1001.0) == MAV_RESULT_DENIED
    assert "1000 m above home" in ap.events[-1].text


def test_a_predicted_breach_holds_once_inside_the_fence() -> None:
    ap = _autopilot(FENCE)
    _flying(ap, (0.0, 0.0, 1.0))
    ap.mode = FlightMode.OFFBOARD
    ap.fence.tick(1.0, _state((4.0, 0.0, 1.0), (1.0, 0.0, 0.0)))  # stops at 4.5: inside
    assert ap.fence.breaches == 0
    ap.fence.tick(1.0, _state((5.0, 0.0, 1.0), (2.0, 0.0, 0.0)))  # stops at 7.0: outside
    assert ap.fence.breaches == 1 and ap.mode is FlightMode.HOLD
    assert ap.events[-1].text.startswith("Geofence breached: x beyond the fence")
    task = ap.plan.task
    assert task is not None and task.target_m.tolist() == pytest.approx([5.85, 0.0, 1.0])
    ap.fence.tick(1.1, _state((5.3, 0.0, 1.0), (1.5, 0.0, 0.0)))  # still braking: once only
    assert ap.fence.breaches == 1
    ap.mode = FlightMode.OFFBOARD  # the operator flies on outward: acted on again
    ap.fence.tick(1.2, _state((5.3, 0.0, 1.0), (1.5, 0.0, 0.0)))
    assert ap.fence.breaches == 2 and ap.mode is FlightMode.HOLD


@pytest.mark.parametrize(
    ("action", "mode", "armed"),
    [(1, FlightMode.OFFBOARD, True), (3, FlightMode.RTL, True), (5, FlightMode.LAND, True)],
)
def test_each_action(action: int, mode: FlightMode, armed: bool) -> None:
    ap = _autopilot(FENCE, action)
    _flying(ap, (0.0, 0.0, 1.0))
    ap.mode = FlightMode.OFFBOARD
    ap.fence.tick(1.0, _state((5.0, 0.0, 3.8), (0.0, 0.0, 1.0)))  # climbing through the top
    assert ap.fence.breaches == 1 and ap.mode is mode and ap.armed is armed


def test_terminate_stops_the_motors_and_none_does_nothing() -> None:
    ap = _autopilot(FENCE, 4)
    _flying(ap, (0.0, 0.0, 1.0))
    ap.fence.tick(1.0, _state((6.5, 0.0, 1.0), (0.0, 0.0, 0.0)))  # already outside
    assert not ap.armed and "Flight termination" in ap.events[-1].text
    ap = _autopilot(FENCE, 0)
    _flying(ap, (0.0, 0.0, 1.0))
    ap.fence.tick(1.0, _state((6.5, 0.0, 1.0), (0.0, 0.0, 0.0)))
    assert ap.fence.breaches == 0 and ap.armed


def _waypoint(seq: int, p_m: tuple[float, float, float]) -> MissionItem:
    lat, lon, _ = ORIGIN.world_to_global(p_m)
    return MissionItem(seq, 6, 16, 0, 1, 0, 0, 0, math.nan, degE7(lat), degE7(lon), p_m[2])


def test_a_mission_with_an_item_outside_is_not_feasible() -> None:
    ap = _autopilot(FENCE)
    inside = [_waypoint(0, (0.0, 0.0, 1.0)), _waypoint(1, (5.0, 5.0, 3.0))]
    assert ap.fence.mission_problem(0, inside) is None
    outside = [*inside, _waypoint(2, (40.0, 0.0, 1.0))]
    assert ap.fence.mission_problem(0, outside) == "item 2 outside the geofence"
    assert ap.events[-1].text == "Geofence violation for waypoint 2"
    assert ap.fence.mission_problem(1, outside) is None  # fence and rally lists: not checked
    delay = MissionItem(0, 2, 93, 0, 1, 2.0, -1, -1, -1, 0, 0, 0.0)  # NAV_DELAY: no position
    land = MissionItem(2, 6, 21, 0, 1, 0, 0, 0, math.nan, 0, 0, 0.0)  # land where it is
    assert ap.fence.mission_problem(0, [delay, *inside[1:], land]) is None
