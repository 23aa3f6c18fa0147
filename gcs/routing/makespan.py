"""Objective ``makespan``: the earliest time by which the whole fleet is done, by bisection.

PyVRP minimises a sum; a min-max objective is reached through its decision version: "can
every goal be served with every route ending by T?" is a PyVRP run with T as the end of each
vehicle's shift (the flight-time sum still ordering the routes within it). The first run has no
deadline and gives an upper bound; the lower bound is the longest single-goal route the best
vehicle flies for any goal; each probe halves the gap, and the time limit is shared between
the runs (a large problem's first run gets half of it, since every probe must serve as
many goals as it did). The result is the complete solution with the smallest makespan seen.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from gcs.routing import pyvrp_model
from gcs.routing.problem import RoutingProblem
from gcs.routing.schedule import route_times, route_violations

PROBES = 6
"""Bisection runs after the first (unbounded) one."""
FIRST_SHARE_LARGE = 0.5
"""Share of the limit the first (unbounded) run of a large problem gets: its search starts
from an insertion and needs time to serve every goal, and each probe must serve as many."""
PROBES_LARGE = 2
"""Bisection runs of a large problem (each must serve every goal in its share)."""
GAP_REL = 0.005
"""Stop when the bounds are this close (relative to the upper bound)."""


def _lower_bound_s(problem: RoutingProblem, allowed: NDArray[np.bool_], goals: list[int]) -> float:
    """No route serving goal g can end before its best vehicle's single-goal route."""
    n_v = problem.n_vehicles
    best = 0.0
    for g in goals:
        goal = problem.goals[g]
        ends = []
        for v in map(int, np.flatnonzero(allowed[:, g])):
            veh = problem.vehicles[v]
            back = problem.leg_s(v, n_v + g, v) if veh.return_to == "start" else 0.0
            out = problem.leg_s(v, v, n_v + g)
            ends.append(max(out, goal.earliest_s) + goal.service_s + back)
        best = max(best, min(ends, default=0.0))
    return best


def _score(problem: RoutingProblem, orders: list[list[int]]) -> tuple[int, float, float]:
    """(goals served by feasible routes, makespan, flight sum) of a set of orders."""
    routes = [route_times(problem, v, o) for v, o in enumerate(orders)]
    ok = [r for r in routes if not route_violations(problem, r)]
    served = sum(len(r.stops) for r in ok)
    if len(ok) < len(routes):
        return served, math.inf, math.inf
    return served, max((r.end_s for r in ok if r.stops), default=0.0), sum(r.flight_s for r in ok)


def solve_makespan(
    problem: RoutingProblem,
    allowed: NDArray[np.bool_],
    goals: list[int],
    time_limit_s: float,
    progress: Callable[[float], None] | None = None,
    seed: int = 0,
) -> list[list[int]]:
    """Goal orders per vehicle that serve the most goals and, among those, end earliest."""
    share_s = time_limit_s / (PROBES + 2)
    first_s = 2 * share_s
    if len(goals) > pyvrp_model.RANDOM_START_MAX_GOALS:  # a complete first solution first
        first_s = FIRST_SHARE_LARGE * time_limit_s
        share_s = (time_limit_s - first_s) / PROBES_LARGE
    end = time.perf_counter() + time_limit_s
    best = pyvrp_model.solve_orders(problem, goals, first_s, None, seed)
    n_best, hi, _ = _score(problem, best)
    if progress is not None and math.isfinite(hi):
        progress(hi)
    lo = _lower_bound_s(problem, allowed, goals)
    probes = PROBES if len(goals) <= pyvrp_model.RANDOM_START_MAX_GOALS else PROBES_LARGE
    for _ in range(probes):
        if not math.isfinite(hi) or hi - lo <= GAP_REL * hi:
            break
        if time.perf_counter() + 0.5 * share_s > end:  # the runs so far overran their shares
            break
        mid = 0.5 * (lo + hi)
        orders = pyvrp_model.solve_orders(problem, goals, share_s, None, seed, mid)
        n, span, _ = _score(problem, orders)
        if n >= n_best and span <= mid + 1e-6:
            best, n_best, hi = orders, n, span
            if progress is not None:
                progress(hi)
        else:
            lo = mid
    return best
