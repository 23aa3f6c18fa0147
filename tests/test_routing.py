"""The routing core (gcs.routing), in-process: optimum of the one-to-one case, every constraint
kept, every goal that is not served reported with its reason."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from gcs.errors import AssignmentError
from gcs.routing.problem import RouteGoal, RouteVehicle, RoutingProblem
from gcs.routing.schedule import route_times
from gcs.routing.solve import NOT_FITTED, solve

LIMIT_S = 0.3


def _line_problem(
    vehicles: list[RouteVehicle], goals: list[RouteGoal], xy: list[tuple[float, float]], **kw: str
) -> RoutingProblem:
    """Points at ``xy`` (starts first, then goals), straight-line costs."""
    pts = np.array(xy, dtype=float)
    cost = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2)
    return RoutingProblem(tuple(vehicles), tuple(goals), cost, **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("return_to", ["stay", "start"])
def test_one_goal_per_vehicle_is_the_hungarian_optimum(seed: int, return_to: str) -> None:
    """Capacity for one goal each: the routes are an assignment, and the optimal one."""
    rng = np.random.default_rng(seed)
    n = 7
    cost = rng.uniform(10.0, 500.0, size=(2 * n, 2 * n))
    np.fill_diagonal(cost, 0.0)
    speeds = rng.uniform(2.0, 9.0, size=n)
    vehicles = tuple(
        RouteVehicle(f"v{v}", speed_mps=float(speeds[v]), payload_kg=1.0, return_to=return_to)  # type: ignore[arg-type]
        for v in range(n)
    )
    goals = tuple(RouteGoal(f"g{g}", payload_kg=1.0) for g in range(n))
    sol = solve(RoutingProblem(vehicles, goals, cost), time_limit_s=LIMIT_S)
    flight = cost[:n, n:] / speeds[:, None]
    if return_to == "start":
        flight = flight + cost[n:, :n].T / speeds[:, None]
    rows, cols = linear_sum_assignment(flight)
    assert not sol.unserved
    assert all(len(r.stops) == 1 for r in sol.routes)
    assert sol.sum_flight_s == pytest.approx(float(flight[rows, cols].sum()), rel=1e-9)


def test_capabilities_and_payloads_are_kept() -> None:
    """A goal only one vehicle can serve is served by it, though another is much closer."""
    vehicles = [
        RouteVehicle("near", payload_kg=0.0),
        RouteVehicle("cam", capabilities=frozenset({"camera"}), payload_kg=0.0),
        RouteVehicle("carrier", payload_kg=1.0),
    ]
    goals = [
        RouteGoal("photo", requires=frozenset({"camera"})),
        RouteGoal("parcel", payload_kg=0.8),
        RouteGoal("plain"),
    ]
    xy = [(0.0, 0.0), (900.0, 0.0), (-900.0, 0.0), (5.0, 0.0), (6.0, 0.0), (7.0, 0.0)]
    sol = solve(_line_problem(vehicles, goals, xy), time_limit_s=LIMIT_S)
    who = {s.goal: r.vehicle for r in sol.routes for s in r.stops}
    assert who[0] == 1  # only "cam" has the camera
    assert who[1] == 2  # only "carrier" can lift the parcel
    assert set(who) == {0, 1, 2}
    assert not sol.unserved


def test_goals_no_vehicle_can_serve_are_reported_with_a_reason() -> None:
    vehicles = [RouteVehicle("a", payload_kg=1.0, endurance_s=100.0, speed_mps=1.0)]
    goals = [
        RouteGoal("ok"),
        RouteGoal("thermal", requires=frozenset({"thermal"})),
        RouteGoal("heavy", payload_kg=2.0),
        RouteGoal("walled"),
        RouteGoal("far"),
        RouteGoal("late", latest_s=5.0),
    ]
    pb = _line_problem(
        vehicles, goals, [(0, 0), (10, 0), (11, 0), (12, 0), (13, 0), (80, 0), (20, 0)]
    )
    cost = pb.cost_m.copy()
    cost[:, 4] = np.inf  # "walled" cannot be reached
    sol = solve(RoutingProblem(pb.vehicles, pb.goals, cost), time_limit_s=LIMIT_S)
    reasons = {u.goal: u.reason for u in sol.unserved}
    assert set(reasons) == {1, 2, 3, 4, 5}
    assert "capability" in reasons[1]
    assert "payload" in reasons[2]
    assert "unreachable" in reasons[3]
    assert "endurance" in reasons[4]
    assert "latest_s" in reasons[5]
    assert sol.routes[0].goals == (0,)


def test_goals_that_fit_no_route_together_are_reported() -> None:
    """Two parcels, room for one: one is served, the other reported (not silently dropped)."""
    vehicles = [RouteVehicle("a", payload_kg=1.0)]
    goals = [RouteGoal("p1", payload_kg=1.0), RouteGoal("p2", payload_kg=1.0)]
    sol = solve(_line_problem(vehicles, goals, [(0, 0), (10, 0), (20, 0)]), time_limit_s=LIMIT_S)
    assert len(sol.routes[0].stops) == 1
    assert [u.reason for u in sol.unserved] == [NOT_FITTED]


def test_time_windows_endurance_and_service_are_met() -> None:
    """An endurance below the longest unconstrained route: the work is shared to fit it."""
    rng = np.random.default_rng(3)
    n_v, n_g = 3, 24
    xy = [tuple(p) for p in rng.uniform(0, 400, size=(n_v + n_g, 2))]
    goals = [
        RouteGoal(
            f"g{g}",
            service_s=20.0,
            earliest_s=300.0 if g % 4 == 0 else 0.0,
            latest_s=500.0 if g % 4 == 0 else math.inf,
        )
        for g in range(n_g)
    ]

    def fleet(endurance_s: float) -> list[RouteVehicle]:
        return [RouteVehicle(f"v{v}", speed_mps=5.0, endurance_s=endurance_s) for v in range(n_v)]

    free = solve(_line_problem(fleet(math.inf), goals, xy), time_limit_s=LIMIT_S)  # type: ignore[arg-type]
    longest_s = max(r.duration_s for r in free.routes)
    endurance_s = 0.8 * longest_s
    pb = _line_problem(fleet(endurance_s), goals, xy)  # type: ignore[arg-type]
    sol = solve(pb, time_limit_s=LIMIT_S)
    assert not sol.unserved
    for r in sol.routes:
        assert r.duration_s <= endurance_s + 1e-6
        for s in r.stops:
            g = pb.goals[s.goal]
            assert g.earliest_s - 1e-6 <= s.start_s <= g.latest_s + 1e-6
            assert s.served_s == pytest.approx(s.start_s + 20.0)
            assert s.start_s >= s.arrive_s


def test_stay_ends_at_the_last_goal_and_start_flies_back() -> None:
    goals = [RouteGoal("g", service_s=10.0)]
    xy = [(0.0, 0.0), (100.0, 0.0)]
    stay = solve(_line_problem([RouteVehicle("a", return_to="stay")], goals, xy), LIMIT_S)
    back = solve(_line_problem([RouteVehicle("a", return_to="start")], goals, xy), LIMIT_S)
    assert stay.routes[0].end_s == pytest.approx(100.0 / 5.0 + 10.0)
    assert back.routes[0].end_s == pytest.approx(2 * 100.0 / 5.0 + 10.0)
    assert back.sum_flight_s == pytest.approx(2 * stay.sum_flight_s)


def test_take_off_waits_on_the_pad_for_a_window() -> None:
    """A first goal that opens late: the vehicle leaves late instead of hovering there."""
    pb = _line_problem(
        [RouteVehicle("a", endurance_s=60.0)],
        [RouteGoal("g", earliest_s=200.0)],
        [(0.0, 0.0), (50.0, 0.0)],
    )
    route = route_times(pb, 0, [0])
    assert route.depart_s == pytest.approx(190.0)
    assert route.stops[0].arrive_s == pytest.approx(200.0)
    assert route.duration_s == pytest.approx(20.0)
    assert solve(pb, LIMIT_S).routes[0].goals == (0,)


def test_makespan_spreads_the_work() -> None:
    """All goals next to one vehicle: sum gives it all, makespan shares them out."""
    rng = np.random.default_rng(5)
    goal_xy = [tuple(p) for p in rng.uniform(0, 50, size=(12, 2))]
    xy = [(0.0, 0.0), (150.0, 0.0), *goal_xy]
    vehicles = [RouteVehicle("a", return_to="stay"), RouteVehicle("b", return_to="stay")]
    goals = [RouteGoal(f"g{g}", service_s=30.0) for g in range(12)]
    by_sum = solve(_line_problem(vehicles, goals, xy), LIMIT_S)  # type: ignore[arg-type]
    by_max = solve(_line_problem(vehicles, goals, xy, objective="makespan"), LIMIT_S)  # type: ignore[arg-type]
    assert by_max.makespan_s < 0.8 * by_sum.makespan_s
    assert by_max.sum_flight_s >= by_sum.sum_flight_s - 1e-6
    assert not by_max.unserved


def test_progress_reports_better_costs() -> None:
    rng = np.random.default_rng(0)
    xy = [tuple(p) for p in rng.uniform(0, 300, size=(33, 2))]
    pb = _line_problem(
        [RouteVehicle(f"v{v}") for v in range(3)], [RouteGoal(f"g{g}") for g in range(30)], xy
    )  # type: ignore[arg-type]
    seen: list[float] = []
    solve(pb, LIMIT_S, progress=seen.append)
    assert seen
    assert all(b <= a for a, b in itertools.pairwise(seen))


def test_malformed_problems_are_refused() -> None:
    with pytest.raises(AssignmentError, match="shape"):
        RoutingProblem((RouteVehicle("a"),), (RouteGoal("g"),), np.zeros((3, 3)))
    with pytest.raises(AssignmentError, match="negative"):
        RoutingProblem((RouteVehicle("a"),), (RouteGoal("g"),), -np.ones((2, 2)))
    with pytest.raises(AssignmentError, match="latest_s"):
        RoutingProblem(
            (RouteVehicle("a"),), (RouteGoal("g", earliest_s=5, latest_s=1),), np.zeros((2, 2))
        )


def test_a_time_limit_shorter_than_the_set_up_still_gives_routes() -> None:
    """The limit covers building the model too; a search is never cut before it placed goals."""
    rng = np.random.default_rng(1)
    xy = [tuple(p) for p in rng.uniform(0, 2000, size=(210, 2))]
    vehicles = [RouteVehicle(f"v{v}") for v in range(10)]
    goals = [RouteGoal(f"g{g}", service_s=10.0) for g in range(200)]
    sol = solve(_line_problem(vehicles, goals, xy), time_limit_s=0.001)  # type: ignore[arg-type]
    assert not sol.unserved


def test_a_large_problem_starts_from_regret_insertion_and_keeps_capabilities() -> None:
    """Above RANDOM_START_MAX_GOALS the search starts from regret insertion: within a short
    limit every goal is served, by a capable vehicle, and no worse than that start."""
    from gcs.routing.insertion import regret_insertion
    from gcs.routing.pyvrp_model import RANDOM_START_MAX_GOALS, build_data, solution_of

    rng = np.random.default_rng(3)
    n_v, n_g = 4, RANDOM_START_MAX_GOALS + 20
    xy = [(float(x), float(y)) for x, y in rng.uniform(0.0, 200.0, size=(n_v + n_g, 2))]
    vehicles = [
        RouteVehicle(f"v{v}", speed_mps=5.0, capabilities=frozenset({"cam"} if v < 2 else ()))
        for v in range(n_v)
    ]
    goals = [
        RouteGoal(f"g{g}", requires=frozenset({"cam"} if g % 5 == 0 else ())) for g in range(n_g)
    ]
    pb = _line_problem(vehicles, goals, xy)
    goals = list(range(n_g))
    start = solution_of(build_data(pb, goals), goals, regret_insertion(pb, goals))
    assert sum(1 for r in start.routes() for a in r if a.is_client()) == n_g
    sol = solve(pb, time_limit_s=1.5)
    assert not sol.unserved
    for r in sol.routes:
        assert all(g % 5 != 0 or r.vehicle < 2 for g in r.goals)  # "cam" goals: v0, v1 only
    assert sol.sum_flight_s <= start.distance() / 100.0 + 1e-6  # PyVRP's units: 0.01 s


@pytest.mark.parametrize("n_g", [20, 320])
def test_makespan_gives_a_large_problems_first_run_half_the_limit(
    n_g: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The makespan bisection's first (unbounded) run must serve every goal, and every probe
    as many: above RANDOM_START_MAX_GOALS it gets half the limit (a 1000-goal run with an
    eighth of 3 s left goals unserved), the probes share the rest."""
    from gcs.routing import makespan, pyvrp_model

    limits: list[float] = []
    real = pyvrp_model.solve_orders

    def recording(problem: RoutingProblem, goals: list[int], limit_s: float, *a: object):  # type: ignore[no-untyped-def]
        limits.append(limit_s)
        return real(problem, goals, min(limit_s, 0.2), *a)  # type: ignore[arg-type]

    monkeypatch.setattr(pyvrp_model, "solve_orders", recording)
    rng = np.random.default_rng(1)
    xy = [(float(x), float(y)) for x, y in rng.uniform(0.0, 100.0, size=(2 + n_g, 2))]
    vehicles = [RouteVehicle("a"), RouteVehicle("b")]
    pb = _line_problem(vehicles, [RouteGoal(f"g{g}") for g in range(n_g)], xy,
                       objective="makespan")  # fmt: skip
    allowed = np.ones((2, n_g), dtype=bool)
    makespan.solve_makespan(pb, allowed, list(range(n_g)), 4.0)
    large = n_g > pyvrp_model.RANDOM_START_MAX_GOALS
    assert limits[0] == pytest.approx(2.0 if large else 1.0)
    assert 2 <= len(limits) <= 1 + (makespan.PROBES_LARGE if large else makespan.PROBES)
    assert all(s == pytest.approx(1.0 if large else 0.5) for s in limits[1:])
