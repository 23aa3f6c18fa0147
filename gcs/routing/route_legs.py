"""What one vehicle flies for its route, as the flight legs missions and predictions are made of
(:class:`gcs.planning.deconflict.predict.FlightLegs`): wait on the pad until the route's
take-off time, take off, the D*+ waypoints of each leg in order with the exact goal position
last, a hold at each goal (its wait for ``earliest_s`` and its ``service_s``: the goal counts as
served when the hold is done), then back to the start and land there (``return = "start"``),
or land at (or hover over) the last goal (``"stay"``, by ``[flight] at_goal``).

A route re-planned in the air (:attr:`RoutePlan.airborne`) starts where the vehicle holds,
without a take-off (its start delay is a hover there), and goes back to its pad
(:attr:`RoutePlan.ends_m`); such a vehicle left without goals flies its leg home and lands.

A hold is relative to the vehicle's arrival, and an autopilot may fly a leg faster than the
reference sitl-sim follows (PX4 does not stop at every waypoint): the wait of each hold is
therefore set from the earliest arrival any vehicle can make, the flight prediction
(:func:`gcs.planning.deconflict.predict.predict`) with unbounded acceleration and no tracking
lag (never later than the real arrival), so that no service starts before its goal's
``earliest_s``; a vehicle that arrives later than that starts its service later.

``gcs.core.mission_build.mission_from_legs`` turns these legs into uploadable items, and
``gcs.planning.deconflict.predict.predict`` into predicted positions in time, the same way as
for a one-to-one path.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from gcs.mission.spec import FlightSpec, Mission, Vec3
from gcs.planning.deconflict.predict import FlightLegs, predict
from gcs.planning.deconflict.profile import VehicleProfile
from gcs.routing.mission_plan import RoutePlan

EARLIEST_ACCEL_MPS2 = 1e3
"""Acceleration of the earliest-arrival prediction (as good as unbounded), m/s^2."""


@dataclass(frozen=True)
class RouteLegs:
    """One vehicle's route as flight legs, and which waypoint serves which goal."""

    legs: FlightLegs
    goal_waypoints: dict[str, int]
    """Goal id -> index of its waypoint in ``legs.waypoints_m``."""


def route_legs(
    plan: RoutePlan, mission: Mission, agent: str, land_z_m: float | None = None
) -> RouteLegs | None:
    """The flight legs of ``agent``'s route (None when its route is empty and it stands on
    the ground).

    ``land_z_m``: ground z under the route's last point, when the mission lands there (the
    caller knows the ground; None: the prediction holds there).
    """
    v = plan.agents.index(agent)
    route = plan.solution.routes[v]
    airborne = agent in plan.airborne
    if not route.stops and not (airborne and plan.legs[agent]):
        return None
    a = mission.agents[v]
    flight: FlightSpec = mission.flight
    end = plan.ends_m.get(agent, a.start_m)
    waypoints: list[Vec3] = []
    holds: list[float] = []
    served: dict[str, int] = {}
    stops = iter(route.stops)
    for leg in plan.legs[agent]:
        points = list(leg.waypoints_m[1:]) or [leg.waypoints_m[-1]]
        is_goal = leg.to in plan.goals
        if is_goal:
            points[-1] = mission.goals[plan.goals.index(leg.to)].position_m
        else:  # back above the pad, then the landing
            points[-1] = (end[0], end[1], end[2] + flight.takeoff_alt_m)
        waypoints += points
        holds += [0.0] * len(points)
        if is_goal:
            stop = next(stops)
            holds[-1] = stop.served_s - stop.arrive_s
            served[leg.to] = len(waypoints) - 1
    legs = FlightLegs(
        agent=agent,
        start_m=a.start_m,
        waypoints_m=tuple(waypoints),
        takeoff_z_m=None if airborne else a.start_m[2] + flight.takeoff_alt_m,
        land_z_m=land_z_m,
        lands=flight.at_goal == "land" or a.return_to == "start" or not route.stops,
        start_delay_s=route.depart_s,
        holds_s=tuple(holds),
        speed_mps=a.cruise_speed_mps or flight.cruise_speed_mps,
    )
    windows = [(served[g.id], g.earliest_s, g.service_s) for g in mission.goals if g.id in served]
    return RouteLegs(timed_holds(legs, sorted(windows), flight), served)


def timed_holds(
    legs: FlightLegs, stops: list[tuple[int, float, float]], flight: FlightSpec
) -> FlightLegs:
    """The legs with each stop's hold (``stops``: waypoint index, earliest_s, service_s, in
    flight order) set to the wait the earliest possible arrival needs before ``earliest_s``,
    and the service."""
    profile = dataclasses.replace(
        VehicleProfile.from_flight(flight), accel_mps2=EARLIEST_ACCEL_MPS2, tracking_lag_s=0.0
    )
    holds = list(legs.holds_s)
    for k, _earliest, service in stops:
        holds[k] = service
    first = 1 if legs.takeoff_z_m is not None else 0  # waypoint_times_s: take-off first
    for k, earliest, service in stops:
        if earliest <= 0.0:
            continue
        trajectory = predict(dataclasses.replace(legs, holds_s=tuple(holds)), profile)
        arrive_s = trajectory.waypoint_times_s[first + k]
        wait_s = max(0.0, earliest - arrive_s)
        holds[k] = round(wait_s + service, 3)
    return dataclasses.replace(legs, holds_s=tuple(holds))
