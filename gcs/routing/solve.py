"""Solve a routing problem: the allowed pairs, the solver's goal orders, the times, the checks.

The solver only decides who serves which goal in which order. The times are computed here
(:mod:`gcs.routing.schedule`) and every route is checked against the windows, the endurance and
the payloads before it is returned; a goal that is in no route is reported in ``unserved`` with
its reason, never dropped silently.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from gcs.errors import AssignmentError
from gcs.mission.spec import default_route_time_limit_s
from gcs.routing import pyvrp_model
from gcs.routing.feasible import allowed_pairs
from gcs.routing.makespan import solve_makespan
from gcs.routing.problem import RoutingProblem, RoutingSolution, UnservedGoal, VehicleRoute
from gcs.routing.schedule import route_times, route_violations

NOT_FITTED = "fits no route together with the other goals (payload, endurance or time windows)"


def solve(
    problem: RoutingProblem,
    time_limit_s: float | None = None,
    progress: Callable[[float], None] | None = None,
    seed: int = 0,
) -> RoutingSolution:
    """Routes for every vehicle, within ``time_limit_s`` (None: the missions' default for
    the problem's goal count); ``progress`` gets each better cost."""
    t0 = time.perf_counter()
    if time_limit_s is None:
        time_limit_s = default_route_time_limit_s(problem.n_goals)
    allowed, dead = allowed_pairs(problem)
    goals = [g for g in range(problem.n_goals) if g not in dead]
    left_s = max(0.0, time_limit_s - (time.perf_counter() - t0))  # the limit is for all of it
    if problem.objective == "makespan":
        orders = solve_makespan(problem, allowed, goals, left_s, progress, seed)
    else:
        orders = pyvrp_model.solve_orders(problem, goals, left_s, progress, seed)
    return solution_from_orders(problem, orders, dead, time.perf_counter() - t0)


def solution_from_orders(
    problem: RoutingProblem, orders: list[list[int]], dead: dict[int, str], solve_s: float
) -> RoutingSolution:
    """The typed solution of a solver's goal orders: times, checks and unserved goals."""
    goals = [g for g in range(problem.n_goals) if g not in dead]
    routes = tuple(_feasible_prefix(problem, v, order) for v, order in enumerate(orders))
    served = {s.goal for r in routes for s in r.stops}
    if len(served) != sum(len(r.stops) for r in routes):
        raise AssignmentError("the solver's solution serves a goal twice")
    unserved = [UnservedGoal(g, reason) for g, reason in dead.items()]
    unserved += [UnservedGoal(g, NOT_FITTED) for g in goals if g not in served]
    return RoutingSolution(
        routes=routes,
        unserved=tuple(sorted(unserved, key=lambda u: u.goal)),
        objective=problem.objective,
        solve_s=solve_s,
    )


def _feasible_prefix(problem: RoutingProblem, v: int, order: list[int]) -> VehicleRoute:
    """The route over ``order``, cut back to its longest feasible beginning.

    The solver's best solution is feasible whenever it found a feasible one; when time ran out
    before, the goals cut off here are reported as not fitted, never flown past their limits.
    """
    for n in range(len(order), -1, -1):
        route = route_times(problem, v, order[:n])
        if not route_violations(problem, route):
            return route
    raise AssignmentError(f"vehicle {problem.vehicles[v].name}: even an empty route is infeasible")
