"""Layout of the operator console pinned by SVG snapshots (pytest-textual-snapshot).

Deterministic content: no simulator, a real plan of missions/paper_4uav.toml (computed by
plan_mission once and stored in tests/data, so that planner changes do not move the pinned
layout), fixed vehicle states and a fixed log clock. Update the pinned files with
``pytest tests/test_tui_snapshot.py --snapshot-update`` after an intended layout change.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcs.mission.spec import load_mission
from gcs.planning.plan_types import Assignment, PathPlan, PlanResult
from gcs.tui.app import GcsApp
from gcs.tui.controller import map_model_of
from gcs.tui.messages import LogLines, MissionLoaded, PlanReady, Telemetry
from gcs.tui.view_models import LogEntry, VehicleView

MISSION = Path(__file__).resolve().parents[1] / "missions" / "paper_4uav.toml"


PLAN_JSON = Path(__file__).resolve().parent / "data" / "tui_plan_paper_4uav.json"


def plan_from_json(data: dict[str, Any]) -> PlanResult:
    """A PlanResult from its ``gcs plan --json`` object."""
    agents, goals = tuple(data["agents"]), tuple(data["goals"])
    matrix = np.array([[np.inf if v is None else v for v in row] for row in data["cost_matrix"]])
    pairs = tuple((agents.index(a["agent"]), goals.index(a["goal"])) for a in data["assignment"])
    chosen = [float(matrix[i, j]) for i, j in pairs]
    assignment = Assignment(
        pairs,
        float(data["total_cost"]),
        max(chosen),
        tuple(agents.index(a) for a in data["unassigned_agents"]),
        tuple(goals.index(g) for g in data["unserved_goals"]),
    )
    paths = {
        aid: PathPlan(
            aid,
            p["goal"],
            p["cost"],
            tuple(tuple(v) for v in p["voxels"]),
            tuple(tuple(w) for w in p["waypoints_m"]),
            p["length_m"],
            p["min_clearance_m"],
        )
        for aid, p in data["paths"].items()
    }
    exact = np.array(data["cost_exact"], dtype=bool)
    return PlanResult(agents, goals, matrix, exact, assignment, paths)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def paper_plan() -> PlanResult:
    return plan_from_json(json.loads(PLAN_JSON.read_text()))


def fixed_vehicles(plan: PlanResult) -> tuple[VehicleView, ...]:
    """Vehicles half-way along their paths; the last one's link has gone quiet."""
    out = []
    for n, aid in enumerate(plan.agents):
        path = plan.paths[aid]
        x, y, z = path.waypoints_m[len(path.waypoints_m) // 2]
        quiet = n == len(plan.agents) - 1
        out.append(
            VehicleView(
                sysid=n + 1,
                agent=aid,
                mode="AUTO.MISSION",
                armed=True,
                battery_pct=90.0 - 5 * n,
                p_world_m=(x, y, z),
                goal=path.goal,
                dist_to_go_m=path.length_m / 2,
                link_age_s=4.2 if quiet else 0.1,
            )
        )
    return tuple(out)


def make_app(plan: PlanResult) -> tuple[GcsApp, Any]:
    app = GcsApp(None, None, clock=lambda: "12:00:00")
    mission = load_mission(MISSION)

    async def fill(pilot: Any) -> None:
        app.post_message(MissionLoaded(mission, map_model_of(mission)))
        app.post_message(PlanReady(plan, "sum"))
        app.post_message(Telemetry(fixed_vehicles(plan)))
        app.post_message(
            LogLines(
                (
                    LogEntry("ok", "vehicles connected: A1=1, A2=2, A3=3, A4=4"),
                    LogEntry("status", "Takeoff detected", 1),
                    LogEntry("error", "A4: link lost (4.2 s)", 4),
                )
            )
        )
        await pilot.pause()
        app.controller.latest = fixed_vehicles(plan)

    return app, fill


def test_layout_80x24(snap_compare: Any, paper_plan: PlanResult) -> None:
    app, fill = make_app(paper_plan)
    assert snap_compare(app, terminal_size=(80, 24), run_before=fill)


def test_layout_160x48(snap_compare: Any, paper_plan: PlanResult) -> None:
    app, fill = make_app(paper_plan)
    assert snap_compare(app, terminal_size=(160, 48), run_before=fill)


def test_abort_dialog_80x24(snap_compare: Any, paper_plan: PlanResult) -> None:
    app, fill = make_app(paper_plan)

    async def fill_then_abort(pilot: Any) -> None:
        await fill(pilot)
        await pilot.press("x")

    assert snap_compare(app, terminal_size=(80, 24), run_before=fill_then_abort)


def test_abort_one_vehicle_dialog_80x24(snap_compare: Any, paper_plan: PlanResult) -> None:
    """f selects in the fleet table (the cursor shows), down moves to A2, X asks about it."""
    app, fill = make_app(paper_plan)

    async def fill_then_abort_one(pilot: Any) -> None:
        await fill(pilot)
        await pilot.press("f", "down", "X")

    assert snap_compare(app, terminal_size=(80, 24), run_before=fill_then_abort_one)


def test_fleet_table_selected_160x48(snap_compare: Any, paper_plan: PlanResult) -> None:
    """The focused fleet table: the cursor on A3 and the one-vehicle keys in the footer."""
    app, fill = make_app(paper_plan)

    async def fill_then_select(pilot: Any) -> None:
        await fill(pilot)
        await pilot.press("f", "down", "down")

    assert snap_compare(app, terminal_size=(160, 48), run_before=fill_then_select)
