"""Route times, in-process: the solver's flight times add each vehicle's leg overhead, take-off
and landing to length over speed, and a planned route's times are what its flight predicts
(:func:`gcs.planning.deconflict.predict.predict` of its legs, the reference sitl-sim flies)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from gcs.mission.spec import load_mission
from gcs.planning.deconflict.predict import predict
from gcs.planning.deconflict.profile import VehicleProfile
from gcs.routing.mission_plan import plan_routes
from gcs.routing.problem import RouteGoal, RouteVehicle, RoutingProblem
from gcs.routing.route_legs import route_legs
from gcs.routing.schedule import route_times

ROOT = Path(__file__).resolve().parent.parent
INSPECTION = ROOT / "missions" / "inspection_4uav.toml"
PREDICT_TOL_S = 0.5
"""Plan against prediction per goal: the plan starts each leg at the previous point, the
prediction where the reference stood when the vehicle came within the acceptance radius."""


def test_flight_times_add_the_overheads_to_length_over_speed() -> None:
    cost = np.array([[0.0, 10.0], [10.0, 0.0]])
    veh = RouteVehicle("A", speed_mps=2.0, leg_overhead_s=1.5, takeoff_s=3.0, landing_s=4.0)
    problem = RoutingProblem((veh,), (RouteGoal("G", service_s=7.0),), cost)
    assert problem.leg_s(0, 0, 1) == pytest.approx(5.0 + 1.5 + 3.0)
    assert problem.leg_s(0, 1, 0) == pytest.approx(5.0 + 1.5 + 4.0)
    assert problem.leg_s(0, 1, 1) == 0.0
    np.testing.assert_allclose(problem.flight_s(0), [[0.0, 9.5], [10.5, 0.0]])
    out, back = problem.out_back_s(0)
    np.testing.assert_allclose((out, back), ([9.5], [10.5]))
    route = route_times(problem, 0, [0])
    assert route.stops[0].arrive_s == pytest.approx(9.5)
    assert route.end_s == pytest.approx(9.5 + 7.0 + 10.5)
    assert route.flight_s == pytest.approx(20.0)
    airborne = dataclasses.replace(problem, vehicles=(dataclasses.replace(veh, airborne=True),))
    assert airborne.leg_s(0, 0, 1) == pytest.approx(6.5)  # no take-off in the air
    np.testing.assert_allclose(airborne.out_back_s(0)[0], [6.5])


def test_planned_route_times_are_the_predicted_flight() -> None:
    mission = load_mission(INSPECTION)
    mission = dataclasses.replace(
        mission, planner=dataclasses.replace(mission.planner, time_limit_s=1.0)
    )
    plan = plan_routes(mission)
    profile = VehicleProfile.from_flight(mission.flight)
    windowed = {g.id for g in mission.goals if g.earliest_s > 0}
    compared = 0
    for v, agent in enumerate(plan.agents):
        route = plan.solution.routes[v]
        rl = route_legs(plan, mission, agent, land_z_m=mission.agents[v].start_m[2])
        if rl is None:
            continue
        trajectory = predict(rl.legs, profile)
        first = 1  # the take-off point comes first in waypoint_times_s
        for stop in route.stops:
            goal = plan.goals[stop.goal]
            if goal in windowed:  # the hold's wait is set from the earliest arrival
                break
            k = rl.goal_waypoints[goal]
            served_s = trajectory.waypoint_times_s[first + k] + rl.legs.hold_at(k)
            assert served_s == pytest.approx(stop.served_s, abs=PREDICT_TOL_S), (agent, goal)
            compared += 1
        if mission.agents[v].return_to == "start" and not any(
            plan.goals[s.goal] in windowed for s in route.stops
        ):
            assert trajectory.end_s == pytest.approx(route.end_s, abs=PREDICT_TOL_S), agent
    assert compared >= 20
    assert all(math.isfinite(r.end_s) for r in plan.solution.routes)


ENDURANCE_MISSION = """\
[world]
bounds_min_m = [0.0, 0.0, 0.0]
bounds_max_m = [30.0, 6.0, 4.0]
resolution_m = 1.0
[planner]
assignment = "routes"
time_limit_s = 0.3
[flight]
cruise_speed_mps = 1.0
battery_reserve = 0.0
[[agents]]
id = "A1"
start_m = [2.5, 2.5, 0.0]
endurance_s = {endurance_s}
[[goals]]
id = "G1"
position_m = [24.5, 2.5, 1.5]
"""


@pytest.mark.parametrize(("endurance_s", "served"), [(60.0, True), (40.0, False)])
def test_endurance_counts_the_flight_not_the_d_star_cost(
    tmp_path: Path, endurance_s: float, served: bool
) -> None:
    """44 m there and back at 1 m/s: a battery of 60 s is enough (the flight with take-off,
    landing and accelerations predicts about 50 s), one of 40 s is not; the D*+ cost of the
    way (twice its length in free space) over the speed would have refused both."""
    path = tmp_path / "endurance.toml"
    path.write_text(ENDURANCE_MISSION.format(endurance_s=endurance_s))
    mission = load_mission(path)
    plan = plan_routes(mission)
    (route,) = plan.solution.routes
    assert bool(route.stops) is served, plan.solution.unserved
    if served:
        rl = route_legs(plan, mission, "A1", land_z_m=0.0)
        assert rl is not None
        end_s = predict(rl.legs, VehicleProfile.from_flight(mission.flight)).end_s
        assert end_s == pytest.approx(route.end_s, abs=PREDICT_TOL_S)
        assert 44.0 < route.end_s < endurance_s


def test_a_predicted_flight_beyond_the_battery_is_named(tmp_path: Path) -> None:
    """The schedule names a vehicle whose predicted flight (about 50 s here) is longer than
    its endurance_s less the reserve; with the battery it was planned for it names none."""
    from gcs.routing.route_deconflict import deconflict_routes

    path = tmp_path / "endurance.toml"
    path.write_text(ENDURANCE_MISSION.format(endurance_s=60.0))
    mission = load_mission(path)
    plan = plan_routes(mission)
    rl = route_legs(plan, mission, "A1", land_z_m=0.0)
    assert rl is not None
    assert deconflict_routes({"A1": rl}, mission).beyond_battery == ()
    weak = dataclasses.replace(mission.agents[0], endurance_s=50.0)
    reserve = dataclasses.replace(mission.flight, battery_reserve=0.2)  # 40 s to plan with
    short = dataclasses.replace(mission, agents=(weak,), flight=reserve)
    assert deconflict_routes({"A1": rl}, short).beyond_battery == ("A1",)
