"""Routing solver choice: PyVRP and OR-Tools on the same seeded instances (bench/route_instances).

Each solver runs at the default time limit and at 10x it; the table gives the flight-time sum
(objective "sum"), the goals left unserved, and the makespan each reaches with objective "makespan"
(OR-Tools: a global span cost; PyVRP: gcs.routing.makespan's bisection). Then one JSON line. Usage:
``python bench/routes_compare.py [--sizes 4x40,16x200,50x1000] [--limit S] [--seed N]``
(needs OR-Tools, which the product does not: ``pip install ortools``).
"""

from __future__ import annotations

import argparse
import json
import time

import routes_ortools
from route_instances import random_problem

from gcs.mission.spec import DEFAULT_ROUTE_TIME_LIMIT_S
from gcs.routing.feasible import allowed_pairs
from gcs.routing.problem import RoutingProblem, RoutingSolution
from gcs.routing.solve import solution_from_orders
from gcs.routing.solve import solve as solve_pyvrp


def solve(problem: RoutingProblem, limit_s: float, solver: str) -> RoutingSolution:
    """The same problem through PyVRP (gcs.routing) or OR-Tools (bench/routes_ortools.py)."""
    if solver == "pyvrp":
        return solve_pyvrp(problem, limit_s)
    t0 = time.perf_counter()
    allowed, dead = allowed_pairs(problem)
    goals = [g for g in range(problem.n_goals) if g not in dead]
    orders = routes_ortools.solve_orders(problem, allowed, goals, limit_s)
    return solution_from_orders(problem, orders, dead, time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sizes", default="4x40,16x200,50x1000")
    ap.add_argument("--limit", type=float, default=DEFAULT_ROUTE_TIME_LIMIT_S)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    rows = []
    for size in args.sizes.split(","):
        n_v, n_g = (int(x) for x in size.split("x"))
        row: dict[str, object] = {"size": size}
        for solver in ("pyvrp", "ortools"):
            for mult in (1, 10):
                sol = solve(random_problem(n_v, n_g, args.seed), args.limit * mult, solver)
                row[f"{solver}_{mult}x_sum_s"] = round(sol.sum_flight_s, 1)
                row[f"{solver}_{mult}x_unserved"] = len(sol.unserved)
                row[f"{solver}_{mult}x_wall_s"] = round(sol.solve_s, 2)
        for solver in ("pyvrp", "ortools"):
            mk = solve(random_problem(n_v, n_g, args.seed, "makespan"), args.limit, solver)
            row[f"{solver}_makespan_s"] = round(mk.makespan_s, 1)
            row[f"{solver}_makespan_unserved"] = len(mk.unserved)
        rows.append(row)
        print(" ".join(f"{k}={v}" for k, v in row.items()), flush=True)
    print(json.dumps({"limit_s": args.limit, "seed": args.seed, "rows": rows}))


if __name__ == "__main__":
    main()
