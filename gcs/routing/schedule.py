"""The times of a route from its goal order: arrivals, waits, service, and the take-off delay.

The solver decides the order; the times are computed here once, the same way for every
solver, so what is reported, checked and flown never depends on a solver's rounding. The
vehicle takes off as late as it can without missing a time window or lengthening the route
(a wait on the pad instead of in the air: the endurance counts from take-off); a vehicle
already in the air leaves at once.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from gcs.routing.feasible import TIME_TOL_S
from gcs.routing.problem import RouteStop, RoutingProblem, VehicleRoute


def _forward(
    problem: RoutingProblem, v: int, order: Sequence[int], depart_s: float
) -> tuple[list[RouteStop], float, float]:
    """Stops, end time and flight time of vehicle v flying ``order`` from ``depart_s``."""
    n_v = problem.n_vehicles
    here, t, flight = v, depart_s, 0.0
    stops: list[RouteStop] = []
    for g in order:
        p = n_v + g
        leg = problem.leg_s(v, here, p)
        flight += leg
        arrive = t + leg
        goal = problem.goals[g]
        start = max(arrive, goal.earliest_s)
        t = start + goal.service_s
        stops.append(RouteStop(goal=g, arrive_s=arrive, start_s=start, served_s=t))
        here = p
    if problem.vehicles[v].return_to == "start" and order:
        leg = problem.leg_s(v, here, v)
        flight += leg
        t += leg
    return stops, t, flight


def route_times(problem: RoutingProblem, v: int, order: Sequence[int]) -> VehicleRoute:
    """Vehicle v's route over ``order`` with the latest take-off that shortens it most."""
    stops, _, _ = _forward(problem, v, order, 0.0)
    # waits absorb a later take-off one after another: W_i = waits up to and including stop i
    waited, depart = 0.0, math.inf
    for s in stops:
        waited += s.start_s - s.arrive_s
        depart = min(depart, waited + problem.goals[s.goal].latest_s - s.start_s)
    depart = max(0.0, min(waited, depart)) if stops else 0.0
    if problem.vehicles[v].airborne:  # a wait in the air is a hover: it leaves at once
        depart = 0.0
    stops, end, flight = _forward(problem, v, order, depart)
    return VehicleRoute(
        vehicle=v, stops=tuple(stops), depart_s=depart, end_s=end if stops else 0.0, flight_s=flight
    )


def route_violations(problem: RoutingProblem, route: VehicleRoute) -> list[str]:
    """What a route breaks (empty when it is feasible): windows, endurance, payload, edges."""
    veh = problem.vehicles[route.vehicle]
    tol = TIME_TOL_S
    out: list[str] = []
    if not math.isfinite(route.flight_s):
        out.append("an edge that cannot be flown")
    for s in route.stops:
        goal = problem.goals[s.goal]
        if s.start_s > goal.latest_s + tol:
            out.append(f"goal {goal.name} served after latest_s")
        if not goal.requires <= veh.capabilities:
            out.append(f"goal {goal.name} needs what {veh.name} lacks")
    if route.duration_s > veh.endurance_s + tol:
        out.append(f"{veh.name} beyond endurance")
    load = sum(problem.goals[s.goal].payload_kg for s in route.stops)
    if load > veh.payload_kg + 1e-9:
        out.append(f"{veh.name} over payload")
    return out
