"""``gcs plan`` without --json on a large problem (issue 16, section 3): the text tables show
the first rows and columns and say how to get all of it, so printing is bounded, not
proportional to agents x goals (in-process, on the printing function itself)."""

from __future__ import annotations

import io
from types import SimpleNamespace
from typing import Any

import numpy as np
from rich.console import Console

from gcs.cli import plan as cli_plan
from gcs.report.plan_text import HOW_TO_GET_ALL


def fake_plan(n_agents: int, n_goals: int) -> Any:
    """A plan result of the shape ``_print_tables`` reads: every agent i assigned goal i."""
    agents = tuple(f"A{i}" for i in range(n_agents))
    goals = tuple(f"T{j}" for j in range(n_goals))
    rng = np.random.default_rng(0)
    paths = {
        agents[i]: SimpleNamespace(
            goal=goals[i], cost=1.0, length_m=2.0, min_clearance_m=0.5, waypoints_m=[(0, 0, 0)]
        )
        for i in range(min(n_agents, n_goals))
    }
    assignment = SimpleNamespace(
        total_cost=float(len(paths)), max_cost=1.0,
        unassigned_agents=tuple(range(n_goals, n_agents)), unserved_goals=(),
    )  # fmt: skip
    return SimpleNamespace(
        agents=agents, goals=goals, cost_matrix=rng.uniform(1, 9, (n_agents, n_goals)),
        cost_exact=np.ones((n_agents, n_goals), dtype=bool), assignment=assignment,
        paths=paths, deconfliction=None, timings_s={"plan": 0.1},
    )  # fmt: skip


def printed(result: Any) -> str:
    out = io.StringIO()
    console = Console(file=out, width=200, color_system=None)
    pairs = len(result.agents) * len(result.goals)
    cli_plan._print_tables(result, "sum", "lazy", pairs, console)
    return out.getvalue()


def test_a_large_problem_prints_a_summary_and_says_how_to_get_all() -> None:
    text = printed(fake_plan(2000, 50))
    lines = text.splitlines()
    assert len(lines) < 150, len(lines)  # bounded: not one row per agent
    assert "1980 more agents, 40 more goals not shown" in text
    assert HOW_TO_GET_ALL in text
    assert "A19 " in text and "A20 " not in text
    assert "and 1930 more" in text  # the unassigned agents' names are capped too


def test_a_small_problem_prints_everything() -> None:
    text = printed(fake_plan(4, 4))
    assert "not shown" not in text
    assert all(f"A{i}" in text for i in range(4)) and all(f"T{j}" in text for j in range(4))
