"""Seeded routing instances for the routing bench: random points, Euclidean-ish costs.

Heterogeneous on purpose: three cruise speeds, a camera on every other vehicle (and on about a
third of the goals' requirements), a payload on a fifth of the goals that only the carriers
take, time windows on a tenth of the goals, endurance that binds, and open routes (``stay``)
on odd vehicles.
"""

from __future__ import annotations

import math

import numpy as np

from gcs.routing.problem import RouteGoal, RouteObjective, RouteVehicle, RoutingProblem

SIZES: tuple[tuple[int, int], ...] = ((4, 40), (16, 200), (50, 1000))
SPEEDS_MPS = (4.0, 6.0, 8.0)


def random_problem(
    n_vehicles: int, n_goals: int, seed: int = 0, objective: RouteObjective = "sum"
) -> RoutingProblem:
    """A seeded instance: points in a square, costs 1.1-1.2 x the straight distance."""
    rng = np.random.default_rng(seed)
    side_m = 60.0 * math.sqrt(n_goals) + 200.0
    n_p = n_vehicles + n_goals
    xy = rng.uniform(0.0, side_m, size=(n_p, 2))
    dist = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=2)
    noise = rng.uniform(0.0, 0.1, size=(n_p, n_p))
    cost = dist * (1.1 + (noise + noise.T) / 2.0)
    per_goal_s = 35.0
    endurance_s = 2.0 * per_goal_s * n_goals / n_vehicles + side_m / min(SPEEDS_MPS)
    carriers = len(range(0, n_vehicles, 3))
    carry_kg = 0.3 * max(4, math.ceil(0.3 * n_goals / carriers))
    vehicles = tuple(
        RouteVehicle(
            name=f"uav{v}",
            speed_mps=SPEEDS_MPS[v % len(SPEEDS_MPS)],
            capabilities=frozenset({"camera"}) if v % 2 == 0 else frozenset(),
            payload_kg=carry_kg if v % 3 == 0 else 0.0,
            endurance_s=endurance_s,
            return_to="start" if v % 2 == 0 else "stay",
        )
        for v in range(n_vehicles)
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
    return RoutingProblem(vehicles, tuple(goals), cost, objective)
