"""``gcs assign --costs FILE.csv``: the optimal assignment of a given cost matrix.

CSV layout: a header row (first cell: any label, then the goal ids), then one row per agent
(its id, then its costs). An empty cell or ``inf`` means unreachable.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rich.console import Console
from rich.table import Table

from gcs.errors import AssignmentError
from gcs.planning.assign import solve_assignment
from gcs.planning.plan_types import Assignment


def add_parser(subparsers: Any) -> None:
    """Register the ``assign`` sub-command."""
    p = subparsers.add_parser(
        "assign",
        help="solve the assignment of a given cost matrix (CSV)",
        description=(
            "Solve an agent-goal assignment from a CSV cost matrix (header row of goal ids, "
            "first column agent ids; an empty cell or 'inf' is unreachable)."
        ),
    )
    p.add_argument("--costs", required=True, type=Path, metavar="FILE.csv", help="cost matrix")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--objective", choices=("sum", "bottleneck"), default="sum")
    p.add_argument("--allow-partial", action="store_true", help="assign what can be served")


def read_costs(path: Path) -> tuple[list[str], list[str], NDArray[np.float64]]:
    """(agent ids, goal ids, costs) of a CSV matrix; AssignmentError naming row and column."""
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = [r for r in csv.reader(fh) if any(cell.strip() for cell in r)]
    except (OSError, UnicodeDecodeError) as exc:
        raise AssignmentError(f"{path}: cannot read: {exc}") from None
    if len(rows) < 2:
        raise AssignmentError(f"{path}: needs a header row of goal ids and at least one agent row")
    goals = [g.strip() for g in rows[0][1:]]
    for c, g in enumerate(goals, start=2):
        if not g:
            raise AssignmentError(f"{path}: row 1, column {c}: empty goal id")
    if not goals:
        raise AssignmentError(f"{path}: row 1: no goal ids after the first column")
    _unique(path, goals, "goal", lambda k: f"row 1, column {k + 2}")
    agents: list[str] = []
    costs = np.empty((len(rows) - 1, len(goals)), dtype=np.float64)
    for r, row in enumerate(rows[1:], start=2):
        if len(row) != len(goals) + 1:
            raise AssignmentError(
                f"{path}: row {r}: expected {len(goals) + 1} columns, got {len(row)}"
            )
        if not row[0].strip():
            raise AssignmentError(f"{path}: row {r}, column 1: empty agent id")
        agents.append(row[0].strip())
        for c, cell in enumerate(row[1:], start=2):
            costs[r - 2, c - 2] = _number(path, cell, r, c)
    _unique(path, agents, "agent", lambda k: f"row {k + 2}, column 1")
    return agents, goals, costs


def _number(path: Path, cell: str, r: int, c: int) -> float:
    text = cell.strip()
    if text == "" or text.lower() in ("inf", "+inf", "infinity"):
        return math.inf
    try:
        v = float(text)
    except ValueError:
        raise AssignmentError(f"{path}: row {r}, column {c}: {text!r} is not a number") from None
    if math.isnan(v) or v < 0:
        raise AssignmentError(f"{path}: row {r}, column {c}: cost must be >= 0, got {text}")
    return v


def _unique(path: Path, ids: list[str], what: str, where: Any) -> None:
    seen: set[str] = set()
    for k, i in enumerate(ids):
        if i in seen:
            raise AssignmentError(f"{path}: {where(k)}: duplicate {what} id {i!r}")
        seen.add(i)


def run(args: argparse.Namespace) -> int:
    """Read, solve, print."""
    agents, goals, costs = read_costs(args.costs)
    a = solve_assignment(costs, args.objective, allow_partial=args.allow_partial, goal_names=goals)
    if args.json:
        print(json.dumps(to_json(agents, goals, costs, a, args.objective)))
    else:
        _print(agents, goals, costs, a, args.objective, Console())
    return 0


def to_json(
    agents: list[str], goals: list[str], costs: NDArray[np.float64], a: Assignment, objective: str
) -> dict[str, Any]:
    """The ``gcs assign --json`` object."""
    return {
        "agents": agents,
        "goals": goals,
        "objective": objective,
        "assignment": [
            {"agent": agents[i], "goal": goals[j], "cost": float(costs[i, j])} for i, j in a.pairs
        ],
        "unassigned_agents": [agents[i] for i in a.unassigned_agents],
        "unserved_goals": [goals[j] for j in a.unserved_goals],
        "total_cost": a.total_cost,
        "max_cost": a.max_cost,
    }


def _print(
    agents: list[str],
    goals: list[str],
    costs: NDArray[np.float64],
    a: Assignment,
    objective: str,
    con: Console,
) -> None:
    chosen = dict(a.pairs)
    title = (
        "Assignment result of the Hungarian Algorithm"
        if objective == "sum"
        else "Bottleneck assignment"
    )
    t = Table(title=title)
    t.add_column("Agent \\ Target")
    for g in goals:
        t.add_column(g, justify="right")
    for i, aid in enumerate(agents):
        t.add_row(
            aid, *(f"{costs[i, j]:.4f}" if chosen.get(i) == j else "0" for j in range(len(goals)))
        )
    con.print(t)
    for i, j in a.pairs:
        con.print(f"{agents[i]} -> {goals[j]}  {costs[i, j]:.4f}")
    con.print(
        f"total cost: [bold]{a.total_cost:.4f}[/bold]   largest single cost: {a.max_cost:.4f}"
    )
    if a.unassigned_agents:
        con.print("unassigned agents: " + ", ".join(agents[i] for i in a.unassigned_agents))
    if a.unserved_goals:
        con.print("unserved goals: " + ", ".join(goals[j] for j in a.unserved_goals))
