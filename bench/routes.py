"""Routing bench (issue 15): seeded heterogeneous instances, 4 x 40, 16 x 200 and 50 x 1000
goals on city maps (D*+ costs between all points) or random points.

Per instance: the time the all-points costs took; the routes at the time limit (default: what
a mission file without one gets for that many goals) with their solve time (wall, and the CPU
the solver got: on a loaded machine far less than the wall time, and the result is worse for
it) and flight-time sum; the best sum of a run 10 x as long and the gap to it; the goals left
unserved; and the one-goal-per-vehicle baseline: today's Hungarian method run in rounds (each
round gives every vehicle at most one more goal, from where it is), which keeps capabilities
and payloads but not time windows nor endurance (its routes that break them are counted). A
table, then one JSON line. Usage: ``python bench/routes.py [--sizes 4x40,16x200,50x1000]
[--map city|random] [--limit S] [--seed N] [--no-ref]``.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from route_instances import city_costs, heterogeneous, random_problem
from scipy.optimize import linear_sum_assignment

from gcs.mission.spec import default_route_time_limit_s
from gcs.routing.feasible import allowed_pairs
from gcs.routing.problem import RoutingProblem
from gcs.routing.schedule import route_times, route_violations
from gcs.routing.solve import solve


def hungarian_rounds(problem: RoutingProblem) -> tuple[float, int, int]:
    """(flight-time sum, goals served, routes breaking windows or endurance) of the baseline."""
    n_v, n_g = problem.n_vehicles, problem.n_goals
    allowed, dead = allowed_pairs(problem)
    flight = [problem.flight_s(v) for v in range(n_v)]
    payload = np.array([g.payload_kg for g in problem.goals])
    cap = np.array([v.payload_kg for v in problem.vehicles])
    load = np.zeros(n_v)
    here = list(range(n_v))
    orders: list[list[int]] = [[] for _ in range(n_v)]
    left = [g for g in range(n_g) if g not in dead]
    while left:
        cols = np.array(left)
        c = np.full((n_v, len(cols)), np.inf)
        for v in range(n_v):
            ok = allowed[v, cols] & (load[v] + payload[cols] <= cap[v] + 1e-9)
            c[v, ok] = flight[v][here[v], n_v + cols[ok]]
        if not np.isfinite(c).any():
            break
        big = 10.0 * float(np.max(c[np.isfinite(c)])) * (len(cols) + 1) + 1.0
        rows, picked = linear_sum_assignment(np.where(np.isfinite(c), c, big))
        for v, k in zip(rows, picked, strict=True):
            if np.isfinite(c[v, k]):
                g = int(cols[k])
                orders[v].append(g)
                here[v], load[v] = n_v + g, load[v] + payload[g]
                left.remove(g)
    routes = [route_times(problem, v, o) for v, o in enumerate(orders)]
    broken = sum(1 for r in routes if route_violations(problem, r))
    return sum(r.flight_s for r in routes), sum(len(o) for o in orders), broken


def run_one(n_v: int, n_g: int, args: argparse.Namespace) -> dict[str, object]:
    """One instance: costs, routes at the limit and at 10x, the baseline."""
    if args.map == "city":
        cost_m, costs_s = city_costs(n_v, n_g, args.seed)
        problem = heterogeneous(cost_m, n_v, n_g, args.seed)
    else:
        t0 = time.perf_counter()
        problem = random_problem(n_v, n_g, args.seed)
        costs_s = time.perf_counter() - t0
    cpu0 = time.process_time()
    limit_s = args.limit or default_route_time_limit_s(n_g)
    sol = solve(problem, limit_s, seed=args.seed)
    cpu_s = time.process_time() - cpu0
    row: dict[str, object] = {
        "size": f"{n_v}x{n_g}",
        "limit_s": limit_s,
        "map": args.map,
        "costs_s": round(costs_s, 2),
        "solve_s": round(sol.solve_s, 2),
        "solve_cpu_s": round(cpu_s, 2),
        "planned_s": round(costs_s + sol.solve_s, 2),
        "sum_flight_s": round(sol.sum_flight_s, 1),
        "unserved": len(sol.unserved),
    }
    if not args.no_ref:
        ref = solve(problem, 10 * limit_s, seed=args.seed)
        best = min(ref.sum_flight_s, sol.sum_flight_s)
        row["ref_sum_flight_s"] = round(ref.sum_flight_s, 1)
        row["ref_unserved"] = len(ref.unserved)
        row["gap_pct"] = round(100.0 * (sol.sum_flight_s / best - 1.0), 2) if best > 0 else None
    base_sum, base_served, base_broken = hungarian_rounds(problem)
    row["baseline_sum_flight_s"] = round(base_sum, 1)
    row["baseline_served"] = base_served
    row["baseline_routes_broken"] = base_broken
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sizes", default="4x40,16x200,50x1000")
    ap.add_argument("--map", choices=("city", "random"), default="city")
    ap.add_argument(
        "--limit", type=float, default=None, help="solver time limit (default: the missions')"
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-ref", action="store_true", help="skip the 10x reference runs")
    args = ap.parse_args()
    rows = []
    cols = ("size", "limit_s", "costs_s", "solve_s", "solve_cpu_s", "planned_s")
    cols += ("sum_flight_s", "unserved")
    cols += ("ref_sum_flight_s", "gap_pct", "baseline_sum_flight_s", "baseline_served")
    print(" ".join(f"{c:>14}" for c in cols), flush=True)
    for size in args.sizes.split(","):
        n_v, n_g = (int(x) for x in size.split("x"))
        row = run_one(n_v, n_g, args)
        rows.append(row)
        print(" ".join(f"{row.get(c, '-')!s:>14}" for c in cols), flush=True)
    print(json.dumps({"bench": "routes", "limit_s": args.limit, "seed": args.seed, "rows": rows}))


if __name__ == "__main__":
    main()
