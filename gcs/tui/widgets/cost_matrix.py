"""The cost matrix (Table I) with the chosen cells highlighted and the total (Table II); for a
routes mission, every vehicle's route with its predicted times instead."""

from __future__ import annotations

import math

from rich.console import Group, RenderableType
from rich.table import Table
from rich.text import Text
from textual.containers import ScrollableContainer
from textual.widgets import Static

from gcs.planning.plan_types import PlanResult
from gcs.tui.palette import agent_colour
from gcs.tui.view_models import RoutesModel

CHOSEN_STYLE = "bold black on #87d75f"


def cell_text(value: float, exact: bool, chosen: bool) -> Text:
    """One entry: four decimals as Table I, '∞' when unreachable, '≥' for a lower bound."""
    if not math.isfinite(value):
        return Text("∞", style="dim red", justify="right")
    body = f"{value:.4f}" if exact else f"≥{value:.1f}"
    style = CHOSEN_STYLE if chosen else ("" if exact else "dim")
    return Text(body, style=style, justify="right")


def matrix_width(plan: PlanResult) -> int:
    """Cells the matrix needs at full precision (so wide matrices scroll, never truncate)."""
    label = max(len(a) for a in plan.agents)
    widths = [
        max(
            len(g),
            *(
                len(cell_text(float(plan.cost_matrix[i, j]), bool(plan.cost_exact[i, j]), False))
                for i in range(len(plan.agents))
            ),
        )
        for j, g in enumerate(plan.goals)
    ]
    return label + sum(w + 2 for w in widths)


def matrix_table(plan: PlanResult, objective: str) -> RenderableType:
    """The rich renderable: the matrix and a summary line."""
    chosen = set(plan.assignment.pairs)
    table = Table(box=None, pad_edge=False, padding=(0, 1), show_edge=False)
    table.add_column("", style="bold", no_wrap=True)
    for g in plan.goals:
        table.add_column(g, justify="right", no_wrap=True)
    for i, aid in enumerate(plan.agents):
        cells = [
            cell_text(float(plan.cost_matrix[i, j]), bool(plan.cost_exact[i, j]), (i, j) in chosen)
            for j in range(len(plan.goals))
        ]
        table.add_row(Text(aid, style=f"bold {agent_colour(plan.agents, aid)}"), *cells)
    a = plan.assignment
    summary = Text.assemble(
        ("total ", "bold"),
        (f"{a.total_cost:.4f}", "bold green"),
        f"  max {a.max_cost:.4f}  ({objective})",
    )
    lines: list[RenderableType] = [table, summary]
    if a.unassigned_agents:
        idle = ", ".join(plan.agents[i] for i in a.unassigned_agents)
        lines.append(Text(f"no goal: {idle}", style="yellow"))
    if a.unserved_goals:
        unserved = ", ".join(plan.goals[j] for j in a.unserved_goals)
        lines.append(Text(f"unserved: {unserved}", style="bold red"))
    return Group(*lines)


def routes_table(routes: RoutesModel, agents: tuple[str, ...]) -> RenderableType:
    """The rich renderable of planned routes: per vehicle its goals in order (each with its
    predicted served time), its pad wait and its end; then the schedule's check."""
    table = Table(box=None, pad_edge=False, padding=(0, 1), show_edge=False)
    for name, justify in (("", "left"), ("goals (served at s)", "left"), ("wait", "right"),
                          ("end", "right")):  # fmt: skip
        table.add_column(name, justify=justify, no_wrap=True)  # type: ignore[arg-type]
    for r in routes.routes:
        stops = " ".join(f"{g}@{t:.0f}" for g, t in zip(r.goals, r.served_s, strict=True))
        table.add_row(
            Text(r.agent, style=f"bold {agent_colour(agents, r.agent)}"),
            stops,
            f"{r.delay_s:.0f}s" if r.delay_s else "-",
            f"{r.end_s:.0f}s",
        )
    served = sum(len(r.goals) for r in routes.routes)
    summary = Text.assemble(
        (f"{served} goals", "bold"),
        f" on {len(routes.routes)} routes ({routes.objective}), end ",
        (f"{routes.predicted_end_s:.0f} s", "bold green"),
        f", min separation {routes.predicted_min_separation_m:.2f} m",
    )
    lines: list[RenderableType] = [table, summary]
    if routes.conflicts_left:
        lines.append(Text(f"{routes.conflicts_left} conflicts left", style="bold red"))
    if routes.unserved:
        left = ", ".join(g for g, _ in routes.unserved)
        lines.append(Text(f"unserved: {left}", style="bold red"))
    return Group(*lines)


def routes_width(routes: RoutesModel) -> int:
    """Cells the routes table needs (long routes scroll, never wrap)."""
    longest = max(
        (sum(len(g) + len(f"{t:.0f}") + 2 for g, t in zip(r.goals, r.served_s, strict=True))
         for r in routes.routes),
        default=0,
    )  # fmt: skip
    return max(longest + 22, 36)


class CostMatrix(ScrollableContainer):
    """Scrollable panel holding the matrix (16 x 16 fits by scrolling)."""

    def __init__(self, *, id: str | None = None) -> None:
        super().__init__(id=id)
        self.plan: PlanResult | None = None
        self._body = Static(Text("press p to plan", style="dim"), id="cost-body")

    def compose(self):  # type: ignore[no-untyped-def]
        yield self._body

    def show(self, plan: PlanResult | None, objective: str = "sum") -> None:
        """Show a plan's matrix and assignment, or the placeholder."""
        self.plan = plan
        if plan is None:
            self._body.update(Text("press p to plan", style="dim"))
            self._body.styles.width = "auto"
            self.border_title = "Cost matrix"
            return
        self._body.styles.width = max(matrix_width(plan), 36)
        self._body.update(matrix_table(plan, objective))
        self.border_title = f"Cost matrix {len(plan.agents)}x{len(plan.goals)}"

    def show_routes(self, routes: RoutesModel, agents: tuple[str, ...]) -> None:
        """Show a routes mission's plan: every vehicle's route (the panel has no matrix)."""
        self.plan = None
        self._body.styles.width = routes_width(routes)
        self._body.update(routes_table(routes, agents))
        n = sum(len(r.goals) for r in routes.routes)
        self.border_title = f"Routes {len(routes.routes)} vehicles, {n} goals"
