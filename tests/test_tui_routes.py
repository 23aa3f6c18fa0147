"""``gcs tui`` with a routes mission (``[planner] assignment = "routes"``): p plans the routes
(the panel lists every vehicle's goals with their predicted times, the map draws each route in
its vehicle's colour), u uploads each route as one mission, g flies them, and served goals turn
into ticks on the map and count up in the fleet table. A vehicle lost mid-route (its motors
stopped by MAV_CMD_INJECT_FAILURE) leaves goals; once the others landed, R routes them again
among those on the ground and they are served.

The first test is in-process (planning only); the second flies real sitl-sim vehicles over
loopback UDP."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest
from test_tui import CONNECT_S, finished, run_action, wait_until

from gcs.mission.spec import load_mission
from gcs.tui.app import GcsApp
from gcs.tui.core_adapter import CoreBackend
from gcs.tui.widgets.cost_matrix import CostMatrix
from gcs.tui.widgets.event_log import EventLog
from gcs.tui.widgets.fleet_table import FleetTable
from gcs.tui.widgets.map_render import GOAL_GLYPH, SERVED_GLYPH
from gcs.tui.widgets.map_view import MapView
from sitl_sim import Fleet

ROUTES = Path(__file__).resolve().parent / "data" / "routes_3v9g.toml"
GOALS = {f"P{k}" for k in range(1, 10)}


def map_text(app: GcsApp) -> str:
    view = app.query_one(MapView)
    return "\n".join(view.render_line(y).text for y in range(view.size.height))


def log_has(app: GcsApp, text: str) -> bool:
    return any(text in line for line in app.query_one(EventLog).plain_lines)


def test_routes_are_planned_and_shown_without_vehicles() -> None:
    async def body() -> None:
        app = GcsApp(ROUTES, None)
        async with app.run_test(size=(120, 40)) as pilot:
            await wait_until(pilot, lambda: finished(app, "open") is not None, 30, "open")
            await run_action(pilot, "p", "plan", 60)
            routes = app.controller.routes
            assert routes is not None and app.controller.plan is None
            goals = [g for r in routes.plan.solution.routes for g in r.goals]
            assert sorted(goals) == list(range(9))  # every goal on one route
            costs = app.query_one(CostMatrix)
            assert costs.border_title is not None
            assert costs.border_title.startswith("Routes ") and "9 goals" in costs.border_title
            body = str(costs.query_one("#cost-body").content.renderables[0].columns[1]._cells)  # type: ignore[attr-defined]
            assert all(f"P{k}@" in body for k in range(1, 10)), body
            view = app.query_one(MapView)
            assert len(view._paths) == len(routes.schedule.routes) >= 2
            assert set(view._owner) == GOALS
            assert GOAL_GLYPH in map_text(app) and SERVED_GLYPH not in map_text(app)
            assert log_has(app, "predicted minimum separation")
            # the objective is the file's: a (sum) is refused, naming the field
            app.history.clear()
            await pilot.press("a")
            await wait_until(pilot, lambda: finished(app, "assign") is not None, 10, "assign")
            result = finished(app, "assign")
            assert result is not None and not result[1] and "planner.objective" in result[2]
            # nothing to upload to
            app.history.clear()
            await pilot.press("u")
            await wait_until(pilot, lambda: finished(app, "upload") is not None, 10, "upload")
            assert finished(app, "upload") == ("upload", False, "no vehicles connected")

    asyncio.run(body())


@pytest.mark.sitl
def test_routes_fly_and_a_lost_vehicles_goals_are_rerouted(tmp_path: Path) -> None:
    asyncio.run(_fly_lose_and_reroute(tmp_path))


async def _fly_lose_and_reroute(tmp_path: Path) -> None:
    mission = load_mission(ROUTES)
    with Fleet(ROUTES, speed=6, log_dir=tmp_path / "sim") as fleet:
        url = fleet.vehicles[0].gcs_pymavlink_url
        app = GcsApp(mission.path, CoreBackend(mission, connect=url))
        async with app.run_test(size=(120, 40)) as pilot:
            await wait_until(
                pilot, lambda: finished(app, "connect") is not None, CONNECT_S, "connect"
            )
            await wait_until(pilot, lambda: len(app.controller.latest) == 3, 10, "telemetry")
            await run_action(pilot, "p", "plan", 60)
            await run_action(pilot, "u", "upload", 60)
            assert finished(app, "upload") == ("upload", True, "3 routes accepted")
            await run_action(pilot, "g", "go", 60)

            def served_by(agent: str) -> tuple[str, ...]:
                v = next(v for v in app.controller.latest if v.agent == agent)
                return v.served

            await wait_until(pilot, lambda: len(served_by("A1")) >= 1, 120, "A1 serving a goal")
            a1_route = app.controller.routes.plan.solution.routes[0].goals  # type: ignore[union-attr]
            assert len(a1_route) > len(served_by("A1"))  # it has goals left
            fleet.inject(1, "motor", "off")
            await wait_until(
                pilot, lambda: log_has(app, "flight over (failed)"), 180, "the first flight's end"
            )

            # the table counts the served goals of each route; the map ticks them
            table = app.query_one(FleetTable)
            rows = {str(table.get_row(k)[6]) for k in "23"}
            assert all("/" in r for r in rows), rows
            ticked = map_text(app).count(SERVED_GLYPH)
            assert ticked >= 3, map_text(app)

            # R routes the goals A1 left among A2 and A3 on the ground; they fly and serve them
            def others_down() -> bool:
                vs = [v for v in app.controller.latest if v.agent in ("A2", "A3")]
                return all(v.landed and not v.armed for v in vs)

            await wait_until(pilot, others_down, 60, "A2 and A3 landed and disarmed")
            left = GOALS - {g for v in app.controller.latest for g in v.served}
            await run_action(pilot, "R", "re-route", 60)
            view = app.query_one(MapView)  # the map and the panel show the new routes
            await wait_until(pilot, lambda: set(view._owner) == left, 10, "the new routes shown")
            assert "A1" not in view._owner.values()
            await wait_until(
                pilot,
                lambda: log_has(app, "flight over (served_with_losses)"),
                180,
                "the re-routed goals served",
            )
            served = {g for v in app.controller.latest for g in v.served}
            assert served == GOALS, served
            assert GOAL_GLYPH not in map_text(app)
