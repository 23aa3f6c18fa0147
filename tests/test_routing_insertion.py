"""The start of large routing problems (gcs.routing.insertion), in-process: the routes regret
insertion builds keep every constraint (capabilities, payloads, time windows, endurance,
a makespan deadline), and a goal only one vehicle can serve goes to that vehicle; the large
search's neighbourhoods are the nearest goals."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.routing.insertion import regret_insertion
from gcs.routing.problem import RouteGoal, RouteVehicle, RoutingProblem
from gcs.routing.schedule import route_times, route_violations


def _problem(
    vehicles: list[RouteVehicle], goals: list[RouteGoal], seed: int, side_m: float = 400.0
) -> RoutingProblem:
    """Random points in a square (starts first), straight-line costs."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0.0, side_m, size=(len(vehicles) + len(goals), 2))
    cost = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2)
    return RoutingProblem(tuple(vehicles), tuple(goals), cost)


def _fleet() -> list[RouteVehicle]:
    """A camera carrier that returns, a plain one that stays, a fast one with a short
    endurance."""
    return [
        RouteVehicle("cam", 5.0, frozenset({"camera"}), payload_kg=1.0, endurance_s=900.0),
        RouteVehicle("plain", 5.0, payload_kg=0.0, endurance_s=900.0, return_to="stay"),
        RouteVehicle("fast", 10.0, payload_kg=0.0, endurance_s=200.0),
    ]


@pytest.mark.parametrize("seed", range(4))
def test_insertion_routes_keep_every_constraint(seed: int) -> None:
    """Camera goals only on the camera vehicle, payloads within its capacity, windows met,
    endurance kept; every goal served when they all fit."""
    rng = np.random.default_rng(seed)
    goals = []
    for g in range(30):
        early = float(rng.uniform(0.0, 300.0)) if g % 5 == 0 else 0.0
        goals.append(
            RouteGoal(
                f"g{g}",
                service_s=float(rng.uniform(1.0, 10.0)),
                requires=frozenset({"camera"}) if g % 7 == 0 else frozenset(),
                payload_kg=0.2 if g % 6 == 1 else 0.0,
                earliest_s=early,
                latest_s=early + 200.0 if g % 5 == 0 else float("inf"),
            )
        )
    problem = _problem(_fleet(), goals, seed)
    orders = regret_insertion(problem, list(range(len(goals))))
    served = [g for o in orders for g in o]
    assert len(served) == len(set(served))
    for v, order in enumerate(orders):
        route = route_times(problem, v, order)
        assert route_violations(problem, route) == []
        if v != 0:
            assert all(g % 7 != 0 and g % 6 != 1 for g in order)  # camera, payload: "cam"
    assert sorted(served) == list(range(len(goals)))


def test_a_goal_only_one_vehicle_can_serve_goes_to_it_and_misfits_are_left_out() -> None:
    """A heavy goal only "cam" carries goes to it; of two goals whose windows cannot both be
    met by the one camera vehicle, one is left out rather than served late."""
    goals = [
        RouteGoal("heavy", payload_kg=0.9),
        RouteGoal("other heavy", payload_kg=0.9),  # together over the 1 kg capacity
        RouteGoal("a", requires=frozenset({"camera"}), service_s=50.0, latest_s=30.0),
        RouteGoal("b", requires=frozenset({"camera"}), service_s=50.0, latest_s=30.0),
    ]
    problem = _problem(_fleet(), goals, 0, side_m=50.0)
    orders = regret_insertion(problem, list(range(len(goals))))
    assert orders[1] == [] and orders[2] == []
    assert len({0, 1} & set(orders[0])) == 1
    assert len({2, 3} & set(orders[0])) == 1
    assert route_violations(problem, route_times(problem, 0, orders[0])) == []


def test_insertion_keeps_a_deadline_and_stops_at_its_time() -> None:
    """Every route ends by ``end_by_s``; past ``stop_at`` no goal is inserted."""
    goals = [RouteGoal(f"g{g}", service_s=20.0) for g in range(20)]
    problem = _problem(_fleet(), goals, 5)
    orders = regret_insertion(problem, list(range(20)), end_by_s=150.0)
    for v, order in enumerate(orders):
        route = route_times(problem, v, order)
        assert route.end_s - route.depart_s <= 150.0 + 1e-6 or not order
        assert route.end_s <= 150.0 + 1e-6
    assert regret_insertion(problem, list(range(20)), stop_at=0.0) == [[], [], []]


def test_the_large_search_neighbours_are_the_nearest_goals_nearest_first() -> None:
    """Each goal's neighbours: the NEIGHBOURS other goals nearest it, never itself."""
    from gcs.routing.pyvrp_model import build_data
    from gcs.routing.pyvrp_search import NEIGHBOURS, neighbours

    goals = [RouteGoal(f"g{g}") for g in range(NEIGHBOURS + 10)]
    problem = _problem(_fleet(), goals, 2)
    n_v = problem.n_vehicles
    near = neighbours(build_data(problem, list(range(len(goals)))))
    cost = problem.cost_m[n_v:, n_v:]
    for act, found in near.items():
        got = [a.idx for a in found]
        assert act.idx not in got and len(got) == NEIGHBOURS
        # nearest first, up to PyVRP's rounding of the times to 0.01 s (0.05 m at 5 m/s)
        d = cost[act.idx, got]
        assert (np.diff(d) >= -0.1).all()
        rest = np.setdiff1d(np.arange(len(goals)), [*got, act.idx])
        assert d.max() <= cost[act.idx, rest].min() + 0.1
