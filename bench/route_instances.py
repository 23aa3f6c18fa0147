"""Seeded routing instances for the routing benches: on a city map (D*+ costs between all
points, :mod:`gcs.routing.costs`) or on random points (Euclidean-ish costs, no search).

The vehicles are timed as ``gcs plan`` times them (:mod:`gcs.routing.leg_time`: length over
speed plus each leg's accelerations, the take-off and the landing), and city costs are the
lengths the D*+ costs bound, as a routes mission gives the solver.

Heterogeneous on purpose: three cruise speeds, a camera on every other vehicle (and in about
a third of the goals' requirements), a payload on a fifth of the goals that only the carriers
(every third vehicle) take, time windows on a tenth of the goals, an endurance that binds, and
open routes (``stay``) on odd vehicles.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numpy.typing import NDArray

from gcs.mission.spec import FlightSpec, PlannerSpec
from gcs.planning.citymap import generate_city
from gcs.planning.costmodel import FREE_COST_PER_M, cell_costs
from gcs.routing.costs import DEFAULT_NEAREST, point_costs
from gcs.routing.leg_time import leg_overheads
from gcs.routing.problem import RouteGoal, RouteObjective, RouteVehicle, RoutingProblem

SIZES: tuple[tuple[int, int], ...] = ((4, 40), (16, 200), (50, 1000))
SPEEDS_MPS = (4.0, 6.0, 8.0)
CITY_SHAPES: dict[int, tuple[int, int, int]] = {
    40: (60, 60, 15),
    200: (100, 100, 20),
    1000: (160, 160, 20),
}
"""City grid per goal count: about the same density of goals in the streets."""


def heterogeneous(
    cost_m: NDArray[np.float64],
    n_vehicles: int,
    n_goals: int,
    seed: int = 0,
    objective: RouteObjective = "sum",
) -> RoutingProblem:
    """The fleet and goals described above, on the given all-points costs."""
    rng = np.random.default_rng(seed + 1)
    goal_costs = cost_m[n_vehicles:, n_vehicles:].copy()
    np.fill_diagonal(goal_costs, np.inf)
    nearest_m = float(np.median(np.min(goal_costs, axis=1)))
    reach_m = float(np.max(np.where(np.isfinite(cost_m), cost_m, 0.0)))
    per_goal_s = 17.5 + nearest_m / min(SPEEDS_MPS)
    endurance_s = 2.0 * per_goal_s * n_goals / n_vehicles + reach_m / min(SPEEDS_MPS)
    carriers = len(range(0, n_vehicles, 3))
    carry_kg = 0.3 * max(4, math.ceil(0.3 * n_goals / carriers))
    vehicles = []
    for v in range(n_vehicles):
        speed_mps = SPEEDS_MPS[v % len(SPEEDS_MPS)]
        over = leg_overheads(FlightSpec(), speed_mps)
        vehicles.append(
            RouteVehicle(
                name=f"uav{v}",
                speed_mps=speed_mps,
                capabilities=frozenset({"camera"}) if v % 2 == 0 else frozenset(),
                payload_kg=carry_kg if v % 3 == 0 else 0.0,
                endurance_s=endurance_s,
                return_to="start" if v % 2 == 0 else "stay",
                leg_overhead_s=over.leg_s,
                takeoff_s=over.takeoff_s,
                landing_s=over.landing_s,
            )
        )
    goals = []
    for g in range(n_goals):
        u = rng.uniform()
        earliest, latest = 0.0, math.inf
        if rng.uniform() < 0.1:
            earliest = float(rng.uniform(0.0, endurance_s / 2.0))
            latest = earliest + endurance_s / 4.0
        goals.append(
            RouteGoal(
                name=f"g{g}",
                service_s=float(rng.uniform(5.0, 30.0)),
                requires=frozenset({"camera"}) if u < 0.3 else frozenset(),
                payload_kg=0.3 if 0.3 <= u < 0.5 else 0.0,
                earliest_s=earliest,
                latest_s=latest,
            )
        )
    return RoutingProblem(tuple(vehicles), tuple(goals), cost_m, objective)


def random_problem(
    n_vehicles: int, n_goals: int, seed: int = 0, objective: RouteObjective = "sum"
) -> RoutingProblem:
    """Points in a square, costs 1.1-1.2 x the straight distance."""
    rng = np.random.default_rng(seed)
    side_m = 60.0 * math.sqrt(n_goals) + 200.0
    n_p = n_vehicles + n_goals
    xy = rng.uniform(0.0, side_m, size=(n_p, 2))
    dist = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=2)
    noise = rng.uniform(0.0, 0.1, size=(n_p, n_p))
    cost = dist * (1.1 + (noise + noise.T) / 2.0)
    return heterogeneous(cost, n_vehicles, n_goals, seed, objective)


def city_costs(n_vehicles: int, n_goals: int, seed: int = 0) -> tuple[NDArray[np.float64], float]:
    """All-points lengths (metres: D*+ costs over FREE_COST_PER_M, as a routes mission gives
    the solver) on a seeded city map, and the seconds the D*+ costs took (nearest mode beyond
    2 x DEFAULT_NEAREST goals, as ``gcs plan`` does)."""
    shape = CITY_SHAPES.get(n_goals, (100, 100, 20))
    city = generate_city(shape, 1.0, seed=seed, n_agents=n_vehicles, n_goals=n_goals)
    world = city.world
    t0 = time.perf_counter()
    cost = cell_costs(world.occupancy, PlannerSpec())
    starts = np.array([world.voxel_of(p) for p in city.starts_m])
    goals = np.array([world.voxel_of(p) for p in city.goals_m])
    nearest = DEFAULT_NEAREST if n_goals > 2 * DEFAULT_NEAREST else None
    pc = point_costs(cost, starts, goals, world.resolution_m, nearest)
    return pc.cost_m / FREE_COST_PER_M, time.perf_counter() - t0
