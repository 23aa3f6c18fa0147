"""What ``gcs plan`` prints for a routes mission: each vehicle's route with its times, the
goals left unserved with their reasons, the totals and the time per stage.

Like :mod:`gcs.report.plan_text`, a large plan prints its first rows and a line pointing to
``--json``, which has every route, stop and leg.
"""

from __future__ import annotations

import itertools

from rich.console import Console
from rich.table import Table

from gcs.report.plan_text import MAX_LINES, MAX_ROWS, left_out
from gcs.routing.mission_plan import RoutePlan
from gcs.routing.route_deconflict import RouteDeconfliction

MAX_STOPS = 12
"""Stops of one route printed as text."""


def print_routes(plan: RoutePlan, con: Console, schedule: RouteDeconfliction | None = None) -> None:
    """Routes table, unserved goals, totals, the routes' deconfliction and timings."""
    sol = plan.solution
    what = "minimum total flight time" if sol.objective == "sum" else "earliest end (makespan)"
    when = "predicted with the start delays, " if schedule is not None else ""
    table = Table(title=f"Routes ({what}; times {when}in s from the common start)")
    for col in ("Agent", "Goals", "Take-off", "Route: goal (served at)", "Ends", "Flight"):
        table.add_column(
            col, justify="left" if col in ("Agent", "Route: goal (served at)") else "right"
        )
    for r in itertools.islice(sol.routes, MAX_ROWS):
        agent = plan.agents[r.vehicle]
        back = plan.problem.vehicles[r.vehicle].return_to == "start" and r.stops
        depart_s, end_s, served_s = r.depart_s, r.end_s, {}
        if schedule is not None and agent in schedule.routes:
            depart_s = schedule.routes[agent].legs.start_delay_s
            end_s, served_s = schedule.ends_s.get(agent, end_s), schedule.served_s
        stops = [
            f"{plan.goals[s.goal]} ({served_s.get(plan.goals[s.goal], s.served_s):.1f})"
            for s in r.stops[:MAX_STOPS]
        ]
        if len(r.stops) > MAX_STOPS:
            stops.append(f"... {len(r.stops) - MAX_STOPS} more")
        route = " > ".join(stops) + (" > start" if back else "") if r.stops else "(none)"
        table.add_row(
            agent,
            str(len(r.stops)),
            f"{depart_s:.1f}" if r.stops else "",
            route,
            f"{end_s:.1f}" if r.stops else "",
            f"{r.flight_s:.1f}",
        )
    con.print(table)
    line = left_out([(len(sol.routes), MAX_ROWS, "routes")])
    if line is not None:
        con.print(line)
    for u in sol.unserved[:MAX_LINES]:
        con.print(f"[bold red]unserved[/bold red] {plan.goals[u.goal]}: {u.reason}")
    line = left_out([(len(sol.unserved), MAX_LINES, "unserved goals")])
    if line is not None:
        con.print(line)
    served = sum(len(r.stops) for r in sol.routes)
    con.print(
        f"served [bold]{served}[/bold] of {len(plan.goals)} goals   total flight "
        f"{sol.sum_flight_s:.1f} s   makespan {sol.makespan_s:.1f} s"
    )
    if schedule is not None:
        print_schedule(schedule, con)
    con.print("timings: " + "  ".join(f"{k} {v * 1000:.1f} ms" for k, v in plan.timings_s.items()))


def print_schedule(schedule: RouteDeconfliction, con: Console) -> None:
    """The routes in time: predicted least separation, start delays, conflicts left."""
    sep = schedule.predicted_min_separation_m
    delays = [f"{a} +{d:.1f} s" for a, d in schedule.added_delay_s.items() if d > 0]
    con.print(
        f"deconfliction: predicted least separation {sep:.2f} m; start delays: "
        + (", ".join(delays) if delays else "none")
    )
    for c in schedule.unresolved[:MAX_LINES]:
        con.print(
            f"[bold red]conflict[/bold red] {c.a}-{c.b} {c.distance_m:.2f} m at {c.time_s:.1f} s "
            "(gcs fly refuses these routes; --no-deconflict flies them)"
        )
    if schedule.late_goals:
        con.print(f"[yellow]late[/yellow] with the delays: {', '.join(schedule.late_goals)}")
    if schedule.beyond_battery:
        who = ", ".join(schedule.beyond_battery)
        con.print(
            f"[bold red]battery[/bold red]: the predicted flight of {who} eats into the reserve"
        )
