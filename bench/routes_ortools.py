"""The OR-Tools side of the solver comparison (bench/routes_compare.py): a routing problem as an
OR-Tools routing model, and its best solution back as goal orders.

Encoding (OR-Tools' routing idioms): each vehicle starts at its own start node and ends there
(``return = "start"``) or at a shared virtual end reached from anywhere at no cost (``"stay"``).
A time dimension with per-vehicle transits (flight at the vehicle's speed plus the service of the
node left), slack for waits, goal time windows as cumul ranges, endurance as the vehicle's span
upper bound; a payload dimension with per-vehicle capacities; allowed vehicles per goal; every
goal a disjunction with a penalty far above any route cost. Objective ``sum``: the arc costs;
``makespan``: a global span cost on the time dimension, arc costs as the tie-break.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from ortools.constraint_solver import pywrapcp, routing_enums_pb2

from gcs.routing.problem import RoutingProblem

TIME_UNITS_PER_S = 100
G_PER_KG = 1000
PENALTY = 1 << 40
HORIZON = 1 << 40


def _units(seconds: float, up: bool) -> int:
    """Seconds as integer units, rounded so that a route the solver accepts stays feasible."""
    if not math.isfinite(seconds):
        return HORIZON
    scaled = seconds * TIME_UNITS_PER_S
    return math.ceil(scaled - 1e-9) if up else math.floor(scaled + 1e-9)


def solve_orders(
    problem: RoutingProblem,
    allowed: NDArray[np.bool_],
    goals: list[int],
    time_limit_s: float,
    progress: Callable[[float], None] | None = None,
) -> list[list[int]]:
    """Goal order per vehicle from OR-Tools' best solution within the time limit."""
    n_v = problem.n_vehicles
    orders: list[list[int]] = [[] for _ in problem.vehicles]
    if not goals:
        return orders
    stay = n_v + len(goals)
    n_nodes = stay + 1
    starts = list(range(n_v))
    ends = [v if veh.return_to == "start" else stay for v, veh in enumerate(problem.vehicles)]
    manager = pywrapcp.RoutingIndexManager(n_nodes, n_v, starts, ends)
    routing = pywrapcp.RoutingModel(manager)
    points = np.array(list(range(n_v)) + [n_v + g for g in goals])
    service = np.zeros(n_nodes)
    service[n_v:stay] = [problem.goals[g].service_s for g in goals]
    cache: dict[tuple[int, float], int] = {}
    transit = []
    for v, veh in enumerate(problem.vehicles):
        key = (v if problem.cost_m.ndim == 3 else 0, veh.speed_mps)
        if key not in cache:
            fl = problem.flight_s(v)[np.ix_(points, points)]
            full = np.full((n_nodes, n_nodes), np.inf)
            full[:stay, :stay] = fl
            full[:, stay] = 0.0
            full = full + service[:, None]
            np.fill_diagonal(full, 0.0)
            ints = np.where(np.isfinite(full), np.ceil(full * TIME_UNITS_PER_S - 1e-6), HORIZON)
            cache[key] = routing.RegisterTransitMatrix(ints.astype(np.int64).tolist())
        transit.append(cache[key])
        routing.SetArcCostEvaluatorOfVehicle(transit[v], v)
    caps = [_units(veh.endurance_s, up=False) for veh in problem.vehicles]
    routing.AddDimensionWithVehicleTransitAndCapacity(
        transit, HORIZON, [HORIZON] * n_v, False, "Time"
    )
    time_dim = routing.GetDimensionOrDie("Time")
    for v in range(n_v):
        time_dim.SetSpanUpperBoundForVehicle(caps[v], v)
    for i, g in enumerate(goals):
        goal = problem.goals[g]
        index = manager.NodeToIndex(n_v + i)
        time_dim.CumulVar(index).SetRange(
            _units(goal.earliest_s, up=True), _units(goal.latest_s, up=False)
        )
        # -1: not performed (the disjunction); SetAllowedVehiclesForIndex's binding is broken
        routing.VehicleVar(index).SetValues([-1] + [v for v in range(n_v) if allowed[v, g]])
        routing.AddDisjunction([index], PENALTY)
    if any(problem.goals[g].payload_kg > 0 for g in goals):
        demand = [0] * n_nodes
        for i, g in enumerate(goals):
            demand[n_v + i] = round(problem.goals[g].payload_kg * G_PER_KG)
        cb = routing.RegisterUnaryTransitVector(demand)
        load_caps = [
            HORIZON if not math.isfinite(veh.payload_kg) else round(veh.payload_kg * G_PER_KG)
            for veh in problem.vehicles
        ]
        routing.AddDimensionWithVehicleCapacity(cb, 0, load_caps, True, "Payload")
    if problem.objective == "makespan":
        time_dim.SetGlobalSpanCostCoefficient(100)
    if progress is not None:
        routing.AddAtSolutionCallback(lambda: progress(routing.CostVar().Max() / TIME_UNITS_PER_S))
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = (
        routing_enums_pb2.FirstSolutionStrategy.PARALLEL_CHEAPEST_INSERTION
    )
    params.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    )
    params.time_limit.FromMilliseconds(max(1, round(time_limit_s * 1000)))
    solution = routing.SolveWithParameters(params)
    if solution is None:
        return orders
    for v in range(n_v):
        index = solution.Value(routing.NextVar(routing.Start(v)))
        while not routing.IsEnd(index):
            orders[v].append(goals[manager.IndexToNode(index) - n_v])
            index = solution.Value(routing.NextVar(index))
    return orders
