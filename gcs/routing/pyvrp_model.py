"""A routing problem as PyVRP data, and PyVRP's best solution back as goal orders.

Encoding (PyVRP's own modelling idioms): each vehicle is a vehicle type of one vehicle with its
start as its start depot; it ends at its start (``return = "start"``) or at a shared virtual
depot reached from anywhere at no cost (``"stay"``, an open route). Vehicles that fly the same
matrix at the same speed and may serve the same goals share a routing profile; an edge into a
goal a vehicle may not serve is given a duration no route can absorb, which is how PyVRP's own
instance reader models allowed vehicles. Payloads are a load dimension in grams, endurance is
the vehicle's shift duration, time windows and service times are the clients'. Every goal is
optional with a prize far above any route's cost, so a goal that does not fit together with the
others is left unplanned (and reported) rather than making the whole solution infeasible. The
prize is just above the most a goal can add to a route (two longest edges and its service): a
larger one would outweigh PyVRP's bounded penalties and steer its search to infeasible routes.
A deadline (the end of every vehicle's shift) is what the makespan search tightens.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any, cast

import numpy as np
import pyvrp
from numpy.typing import NDArray

from gcs.routing.insertion import regret_insertion
from gcs.routing.problem import RoutingProblem
from gcs.routing.pyvrp_search import search_large

TIME_UNITS_PER_S = 100
"""Times and costs are integers in PyVRP: hundredths of a second."""
G_PER_KG = 1000
"""Payloads are integers in PyVRP: grams."""
BIG = 1 << 40
"""An edge no route can take (a duration beyond every shift)."""
NO_LIMIT = (1 << 62) - 1
RANDOM_START_MAX_GOALS = 100
"""Up to this many goals the search starts from PyVRP's own (random, improved) solution;
above, from regret insertion and with cheaper iterations (:mod:`gcs.routing.pyvrp_search`),
which within the default time limit come closer to a ten times longer run already at a
couple of hundred goals (bench/routes.py's 16 x 200)."""
UNCUT_INSERTION_MAX_GOALS = 300
"""Up to this many goals the regret insertion runs to its end whatever the time limit."""
SEARCH_SHARE = 0.3
"""Share of a large problem's time limit kept for the search: the insertion stops before."""
POLISH_SHARE = 0.05
"""Share of a large problem's time limit kept for the last local search of its best."""
PROGRESS_EVERY_S = 0.5
"""Progress is reported at least this often while the solver searches."""

STALL_ITERATIONS = 1000
"""On a small problem, stop after this many iterations in a row without a better solution
(PyVRP's NoImprovement; about 0.1 s on ten goals, where the time limit would be idle)."""
STALL_MAX_GOALS = 50
"""Problems up to this many goals may stop on a stall; bigger ones use their time limit."""


def _units(seconds: float, up: bool) -> int:
    """Seconds as integer units, rounded so that a route the solver accepts stays feasible."""
    if not math.isfinite(seconds):
        return NO_LIMIT
    scaled = seconds * TIME_UNITS_PER_S
    return math.ceil(scaled - 1e-9) if up else math.floor(scaled + 1e-9)


class _Stop:
    """PyVRP stopping criterion: the deadline (``time.perf_counter``), STALL_ITERATIONS
    without a better solution once every goal is placed (small problems converge long before
    any deadline), and progress calls.

    ``progress`` gets the best objective so far, in seconds: flight time plus the prize of
    every goal not placed yet, on each improvement and at least every PROGRESS_EVERY_S.
    """

    def __init__(
        self,
        deadline: float,
        time_limit_s: float,
        progress: Callable[[float], None] | None,
        empty_cost: int,
        n_goals: int,
    ) -> None:
        self.deadline = deadline
        self._empty_cost = empty_cost
        self._time_limit_s = time_limit_s
        self._progress = progress
        self._best = math.inf
        self._last = time.perf_counter()
        self._best_seen = math.inf
        self._stalled = 0
        self._stall_after = STALL_ITERATIONS if n_goals <= STALL_MAX_GOALS else None
        self._first: float | None = None

    def __call__(self, best_cost: int) -> bool:
        now = time.perf_counter()
        if self._first is None:
            self._first = now
        if self._progress is not None and (
            best_cost < self._best or now - self._last >= PROGRESS_EVERY_S
        ):
            self._best, self._last = min(self._best, best_cost), now
            self._progress(best_cost / TIME_UNITS_PER_S)
        if best_cost < self._best_seen:
            self._best_seen, self._stalled = best_cost, 0
        else:
            self._stalled += 1
        stalled = self._stall_after is not None and self._stalled >= self._stall_after
        if stalled and best_cost < self._empty_cost:
            return True  # with nothing placed yet, the deadline decides
        # past the deadline, but never with nothing placed yet while the search has had less
        # than the time limit itself (a big problem can use the whole limit on set-up)
        return now > self.deadline and (
            best_cost < self._empty_cost or now > self._first + self._time_limit_s
        )


def _base_matrix(
    problem: RoutingProblem, v: int, goals: list[int], n_loc: int, stay_loc: int | None
) -> NDArray[np.int64]:
    """Integer duration matrix over the model's locations for vehicle v, before capabilities."""
    n_v = problem.n_vehicles
    points = np.array(list(range(n_v)) + [n_v + g for g in goals])
    flight = problem.flight_s(v)[np.ix_(points, points)] * TIME_UNITS_PER_S
    mat = np.full((n_loc, n_loc), BIG, dtype=np.int64)
    k = len(points)
    finite = np.isfinite(flight)
    mat[:k, :k] = np.where(finite, np.ceil(np.where(finite, flight, 0.0)), BIG).astype(np.int64)
    if stay_loc is not None:
        mat[:, stay_loc] = 0
    np.fill_diagonal(mat, 0)
    return mat


def _profiles(
    problem: RoutingProblem, goals: list[int]
) -> tuple[list[NDArray[np.int64]], list[int]]:
    """One matrix per (matrix, speed, goals it is capable of) of the fleet, and each
    vehicle's profile index."""
    n_v = problem.n_vehicles
    stays = any(v.return_to == "stay" for v in problem.vehicles)
    n_loc = n_v + len(goals) + (1 if stays else 0)
    stay_loc = n_v + len(goals) if stays else None
    keys: dict[tuple[int, float, float, float, float, bytes], int] = {}
    bases: dict[tuple[int, float, float, float, float], NDArray[np.int64]] = {}
    matrices: list[NDArray[np.int64]] = []
    profile_of = []
    for v, veh in enumerate(problem.vehicles):
        # only capabilities need the profile: reach, endurance, windows and payloads are
        # PyVRP's own constraints (BIG edges, shift duration, time windows, capacity)
        capable = np.array([problem.goals[g].requires <= veh.capabilities for g in goals])
        takeoff_s = 0.0 if veh.airborne else veh.takeoff_s
        base = (v if problem.cost_m.ndim == 3 else 0, veh.speed_mps, veh.leg_overhead_s,
                takeoff_s, veh.landing_s)  # fmt: skip
        key = (*base, capable.tobytes())
        if key not in keys:
            if base not in bases:
                bases[base] = _base_matrix(problem, v, goals, n_loc, stay_loc)
            mat = bases[base].copy()
            mat[:, n_v : n_v + len(goals)][:, ~capable] = BIG  # no route may enter them
            np.fill_diagonal(mat, 0)
            keys[key] = len(matrices)
            matrices.append(mat)
        profile_of.append(keys[key])
    return matrices, profile_of


def build_data(
    problem: RoutingProblem,
    goals: list[int],
    deadline_s: float = math.inf,
) -> pyvrp.ProblemData:
    """PyVRP data for the given (servable) goals; clients are numbered as ``goals``."""
    n_v = problem.n_vehicles
    matrices, profile_of = _profiles(problem, goals)
    longest = max(int(np.where(m < BIG, m, 0).max()) for m in matrices)
    service = max((_units(problem.goals[g].service_s, up=True) for g in goals), default=0)
    prize = 2 * longest + service + 1
    stays = any(v.return_to == "stay" for v in problem.vehicles)
    n_loc = n_v + len(goals) + (1 if stays else 0)
    stay_loc = n_v + len(goals) if stays else None
    locations = [pyvrp.Location(0.0, 0.0) for _ in range(n_loc)]
    depots = [pyvrp.Depot(location=v) for v in range(n_v)]
    if stay_loc is not None:
        depots.append(pyvrp.Depot(location=stay_loc))
    loads = any(problem.goals[g].payload_kg > 0 for g in goals)
    clients = []
    for i, g in enumerate(goals):
        goal = problem.goals[g]
        clients.append(
            pyvrp.Client(
                location=n_v + i,
                delivery=[round(goal.payload_kg * G_PER_KG)] if loads else [],
                service_duration=_units(goal.service_s, up=True),
                tw_early=_units(goal.earliest_s, up=True),
                tw_late=_units(goal.latest_s, up=False),
                prize=prize,
                required=False,
            )
        )
    types = []
    for v, veh in enumerate(problem.vehicles):
        cap = veh.payload_kg * G_PER_KG
        types.append(
            pyvrp.VehicleType(
                num_available=1,
                capacity=[NO_LIMIT if not math.isfinite(cap) else round(cap)] if loads else [],
                start_depot=v,
                end_depot=v if veh.return_to == "start" or stay_loc is None else n_v,
                shift_duration=_units(veh.endurance_s, up=False),
                tw_late=_units(deadline_s, up=False),
                start_late=0 if veh.airborne else None,  # in the air: no later start
                profile=profile_of[v],
                name=veh.name,
            )
        )
    return pyvrp.ProblemData(
        locations=locations,
        clients=clients,
        depots=depots,
        vehicle_types=types,
        distance_matrices=cast(Any, matrices),
        duration_matrices=cast(Any, matrices),
    )


def solution_of(
    data: pyvrp.ProblemData, goals: list[int], orders: list[list[int]]
) -> pyvrp.Solution:
    """PyVRP's solution of goal orders per vehicle (goal numbers of the problem)."""
    client = {g: i for i, g in enumerate(goals)}
    routes = [
        pyvrp.Route(data, [pyvrp.Activity(pyvrp.ActivityType.CLIENT, client[g]) for g in o], v)
        for v, o in enumerate(orders)
        if o
    ]
    return pyvrp.Solution(data, routes)


def solve_orders(
    problem: RoutingProblem,
    goals: list[int],
    time_limit_s: float,
    progress: Callable[[float], None] | None = None,
    seed: int = 0,
    deadline_s: float = math.inf,
) -> list[list[int]]:
    """Goal order per vehicle of PyVRP's best solution within the time limit (building the
    data and PyVRP's neighbourhoods included, so the limit is the wall time of this call).

    Routes PyVRP could not make feasible are returned as they are: the caller checks them.
    """
    orders: list[list[int]] = [[] for _ in problem.vehicles]
    if not goals:
        return orders
    deadline = time.perf_counter() + time_limit_s
    data = build_data(problem, goals, deadline_s)
    stop = _Stop(deadline, time_limit_s, progress, sum(c.prize for c in data.clients()), len(goals))
    if len(goals) <= RANDOM_START_MAX_GOALS:
        # PyVRP's default start, a local search from a random solution: good on small
        # problems, but not bounded by the time limit (seconds on a thousand goals)
        best = pyvrp.solve(data, stop=stop, seed=seed, collect_stats=False, display=False).best
    else:
        # up to UNCUT_INSERTION_MAX_GOALS the insertion is never cut (a fraction of a
        # second): a limit shorter than the set-up still gives every goal a route
        cut = len(goals) > UNCUT_INSERTION_MAX_GOALS
        insert_by = deadline - SEARCH_SHARE * time_limit_s if cut else math.inf
        pad_s = 1.0 / TIME_UNITS_PER_S
        start = solution_of(
            data, goals, regret_insertion(problem, goals, insert_by, deadline_s, pad_s)
        )
        stop.deadline -= POLISH_SHARE * time_limit_s  # time for search_large's last step
        if time.perf_counter() < stop.deadline:
            best = search_large(data, start, stop, seed, deadline, time_limit_s)
        else:  # no time left to search (a makespan probe on a busy machine)
            best = start
    for route in best.routes():
        orders[route.vehicle_type()] = [goals[a.idx] for a in route if a.is_client()]
    return orders
