"""``gcs plan MISSION``: cost matrix (Table I), assignment (Table II), paths, the schedule
that keeps the vehicles apart (start delays, predicted times, separation, conflicts) and
timings."""

from __future__ import annotations

import argparse
import itertools
import json
import math
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gcs.errors import OutputError
from gcs.mission.spec import load_mission
from gcs.planning.costmodel import cell_costs
from gcs.planning.plan import plan_mission
from gcs.planning.plan_types import PlanResult
from gcs.planning.world import VoxelWorld
from gcs.report.plan_text import MAX_COLS, MAX_LINES, MAX_ROWS, left_out, names_line

if TYPE_CHECKING:  # rich is imported only to print tables: --json never needs it
    from rich.console import Console

FULL_MATRIX_MAX_PAIRS = 400
"""Default mode: the full matrix up to this many agent-goal pairs, lazy exact beyond."""


def add_parser(subparsers: Any) -> None:
    """Register the ``plan`` sub-command."""
    p = subparsers.add_parser(
        "plan",
        help="cost matrix (D*+), assignment (Hungarian) and paths of a mission",
        description=(
            "Plan a mission: D*+ cost of every agent-goal pair (like Table I of the paper), "
            "the optimal assignment (Table II), each agent's path and the time per stage."
        ),
    )
    p.add_argument("mission", help="mission file (.toml)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of tables")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument(
        "--full-matrix",
        dest="full",
        action="store_true",
        default=None,
        help=f"exact cost of every pair (default up to {FULL_MATRIX_MAX_PAIRS} pairs)",
    )
    mode.add_argument(
        "--lazy",
        dest="full",
        action="store_false",
        help="exact costs only for pairs the assignment can pick, lower bounds elsewhere",
    )
    p.add_argument("--allow-partial", action="store_true", help="assign what can be served")
    p.add_argument(
        "--no-deconflict",
        action="store_true",
        help="predict and check the plan's separation only: no start delays, no re-planning",
    )
    p.add_argument("--export-grid", metavar="FILE.npz", type=Path, help="write the voxel grid")
    p.add_argument("--export-octomap", metavar="FILE.bt", type=Path, help="write the map as .bt")


def _check_output(path: Path | None, suffix: str, flag: str) -> None:
    """Refuse an export path that cannot be written, before any work is done."""
    if path is None:
        return
    if path.suffix != suffix:
        raise OutputError(f"{flag} {path}: the file name must end in {suffix}")
    if path.is_dir():
        raise OutputError(f"{flag} {path}: is a folder")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise OutputError(f"{flag} {path}: folder {parent} does not exist")


def run(args: argparse.Namespace) -> int:
    """Plan, print, export."""
    _check_output(args.export_grid, ".npz", "--export-grid")
    _check_output(args.export_octomap, ".bt", "--export-octomap")
    t0 = time.perf_counter()
    mission = load_mission(args.mission)
    load_s = time.perf_counter() - t0
    if mission.planner.assignment == "routes":
        from gcs.cli.plan_routes import run_routes

        return run_routes(args, mission, load_s)
    pairs = len(mission.agents) * len(mission.goals)
    full = args.full if args.full is not None else pairs <= FULL_MATRIX_MAX_PAIRS
    world = VoxelWorld.from_spec(mission.world)
    result = plan_mission(
        mission,
        full_matrix=full,
        world=world,
        allow_partial=args.allow_partial,
        deconflict=not args.no_deconflict,
    )
    result.timings_s["load"] = load_s
    mode = "full" if full else "lazy"
    if args.export_grid is not None:
        world.save_npz(args.export_grid, cell_costs(world.occupancy, mission.planner))
    if args.export_octomap is not None:
        from gcs.planning.octomap_io import write_bt_grid

        write_bt_grid(args.export_octomap, world.occupancy, world.origin_m, world.resolution_m)
    if args.json:
        out = result.to_json()
        out["mode"] = mode
        out["objective"] = mission.planner.objective
        print(json.dumps(out))
    else:
        import sys

        from rich.console import Console

        width = (
            None if sys.stdout.isatty() else max(100, 18 + 13 * min(len(result.goals), MAX_COLS))
        )
        con = Console(width=width)
        _print_tables(result, mission.planner.objective, mode, pairs, con)
        pins = [f"{g.id} to {g.assigned_to}" for g in mission.goals if g.assigned_to]
        if pins:
            con.print("pinned by assigned_to: " + names_line(pins))
    return 0


def _cell(value: float, exact: bool) -> str:
    if math.isinf(value):
        return "unreachable"
    return f"{value:.4f}" if exact else f"[dim]>= {value:.1f}[/dim]"


def _print_tables(result: PlanResult, objective: str, mode: str, pairs: int, con: Console) -> None:
    from rich.table import Table

    searched = int(result.cost_exact.sum())
    why = f"{pairs} pairs" + (f" <= {FULL_MATRIX_MAX_PAIRS}" if mode == "full" else "")
    con.print(f"cost matrix: [bold]{mode}[/bold] ({why}; {searched} of {pairs} entries exact)")
    t1 = Table(title="Cost matrix of UAVs approaching tasks (D*+ cost, voxel units)")
    t1.add_column("Agent \\ Target")
    n_rows, n_cols = min(len(result.agents), MAX_ROWS), min(len(result.goals), MAX_COLS)
    for g in result.goals[:n_cols]:
        t1.add_column(g, justify="right")
    for i, a in enumerate(result.agents[:n_rows]):
        t1.add_row(
            a, *(_cell(result.cost_matrix[i, j], result.cost_exact[i, j]) for j in range(n_cols))
        )
    con.print(t1)
    _say_left_out(con, (len(result.agents), n_rows, "agents"), (len(result.goals), n_cols, "goals"))
    t2 = Table(
        title="Assignment result "
        + ("(Hungarian, minimum total)" if objective == "sum" else "(bottleneck, then total)")
    )
    for col in ("Agent", "Target", "Cost", "Length m", "Clearance m", "Waypoints"):
        t2.add_column(col, justify="left" if col in ("Agent", "Target") else "right")
    for aid, p in itertools.islice(result.paths.items(), MAX_ROWS):
        t2.add_row(
            aid,
            p.goal,
            f"{p.cost:.4f}",
            f"{p.length_m:.2f}",
            f"{p.min_clearance_m:.2f}",
            str(len(p.waypoints_m)),
        )
    con.print(t2)
    _say_left_out(con, (len(result.paths), MAX_ROWS, "assignments"))
    asg = result.assignment
    con.print(
        f"total cost: [bold]{asg.total_cost:.4f}[/bold]   largest single cost: {asg.max_cost:.4f}"
    )
    if asg.unassigned_agents:
        con.print(
            "unassigned agents: " + names_line([result.agents[i] for i in asg.unassigned_agents])
        )
    if asg.unserved_goals:
        names = [
            result.goals[j] + (" (unreachable)" if np.isinf(result.cost_matrix[:, j]).all() else "")
            for j in asg.unserved_goals
        ]
        con.print("unserved goals: " + names_line(names))
    _print_schedule(result, con)
    con.print(
        "timings: " + "  ".join(f"{k} {v * 1000:.1f} ms" for k, v in result.timings_s.items())
    )


def _print_schedule(result: PlanResult, con: Console) -> None:
    """The schedule table, the predicted separation and what resolved each conflict."""
    from rich.table import Table

    dec = result.deconfliction
    if dec is None:
        return
    title = "Schedule (s from the common start)" + ("" if dec.enabled else ": NOT deconflicted")
    t3 = Table(title=title)
    for col in ("Agent", "Start delay s", "Waypoint times s", "At rest s", "Re-planned"):
        t3.add_column(col, justify="left" if col in ("Agent", "Waypoint times s") else "right")
    for aid, s in itertools.islice(dec.schedule.items(), MAX_ROWS):
        times = " ".join(f"{t:.1f}" for t in s.waypoint_times_s)
        t3.add_row(
            aid, f"{s.start_delay_s:.1f}", times, f"{s.end_s:.1f}", "yes" if s.replanned else ""
        )
    con.print(t3)
    _say_left_out(con, (len(dec.schedule), MAX_ROWS, "schedules"))
    sep = dec.predicted_min_separation_m
    shown = f"{sep:.2f} m" if math.isfinite(sep) else "n/a (one vehicle)"
    con.print(
        f"predicted minimum separation: [bold]{shown}[/bold] (separation_m {dec.separation_m:g} m)"
        f"   makespan {dec.makespan_s:.1f} s (unscheduled {dec.makespan_unconstrained_s:.1f} s)"
    )
    conflicts = dec.conflicts_json()
    for c in conflicts[:MAX_LINES]:
        a, b = c["agents"]
        fix = c["resolved_by"] or "not resolved"
        con.print(f"conflict {a}-{b} at {c['time_s']:.1f} s ({c['distance_m']:.2f} m): {fix}")
    _say_left_out(con, (len(conflicts), MAX_LINES, "conflicts"))
    for u in dec.unresolved[:MAX_LINES]:
        con.print(
            f"[bold red]unresolved conflict[/bold red] {u.a}-{u.b} at {u.time_s:.1f} s "
            f"({u.distance_m:.2f} m between centres)"
        )
    _say_left_out(con, (len(dec.unresolved), MAX_LINES, "unresolved conflicts"))


def _say_left_out(con: Console, *what: tuple[int, int, str]) -> None:
    """One line naming the rows a table left out, if any (``(total, shown, noun)``)."""
    line = left_out(what)
    if line is not None:
        con.print(line)
