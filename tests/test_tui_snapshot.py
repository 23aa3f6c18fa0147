"""Layout of the operator console pinned by SVG snapshots (pytest-textual-snapshot).

Deterministic content: no simulator, the real plan of missions/paper_4uav.toml (plan_mission
is deterministic), fixed vehicle states and a fixed log clock. Update the pinned files with
``pytest tests/test_tui_snapshot.py --snapshot-update`` after an intended layout change.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from gcs.mission import load_mission
from gcs.plan import plan_mission
from gcs.plan_types import PlanResult
from gcs.tui.app import GcsApp
from gcs.tui.controller import map_model_of
from gcs.tui.messages import LogLines, MissionLoaded, PlanReady, Telemetry
from gcs.tui.view_models import LogEntry, VehicleView

MISSION = Path(__file__).resolve().parents[1] / "missions" / "paper_4uav.toml"


@pytest.fixture(scope="module")
def paper_plan() -> PlanResult:
    return plan_mission(load_mission(MISSION), full_matrix=True)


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
