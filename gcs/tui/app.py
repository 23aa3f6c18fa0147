"""The operator console: map, fleet table, cost matrix and event log, with the fleet's actions."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import ClassVar

from textual.app import App, ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.widgets import Footer, Header

from gcs.mission import Objective
from gcs.tui.backend import FleetBackend
from gcs.tui.commands import FleetCommands
from gcs.tui.confirm import ConfirmAbort, ConfirmQuit, OpenMission
from gcs.tui.controller import Controller
from gcs.tui.messages import ActionFinished, LogLines, MissionLoaded, PlanReady, Telemetry
from gcs.tui.view_models import LogEntry
from gcs.tui.widgets.cost_matrix import CostMatrix
from gcs.tui.widgets.event_log import EventLog
from gcs.tui.widgets.fleet_table import FleetTable
from gcs.tui.widgets.map_view import MapView


class GcsApp(App[int]):
    """``gcs tui``: one screen to plan, assign, upload and fly the fleet."""

    CSS_PATH = "app.tcss"
    TITLE = "gcs"
    COMMANDS = App.COMMANDS | {FleetCommands}
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("p", "plan", "Plan"),
        Binding("a", "assign('sum')", "Sum", show=False),
        Binding("b", "assign('bottleneck')", "Bottleneck", show=False),
        Binding("u", "upload", "Upload"),
        Binding("g", "go", "Go"),
        Binding("h", "hold", "Hold"),
        Binding("r", "rtl", "RTL", show=False),
        Binding("l", "land", "Land"),
        Binding("x", "abort", "Abort"),
        Binding("R", "replan", "Re-plan", show=False),
        Binding("o", "open", "Open", show=False),
        Binding("q", "request_quit", "Quit"),
    ]

    def __init__(
        self,
        mission_path: str | Path | None,
        backend: FleetBackend | None,
        *,
        clock: Callable[[], str] | None = None,
    ) -> None:
        super().__init__()
        self._clock = clock
        self.mission_path = str(mission_path) if mission_path is not None else ""
        self.controller = Controller(self, backend)
        self.history: list[tuple[str, bool, str]] = []
        """Every finished action: (name, ok, detail), for tests and the exit code."""

    def compose(self) -> ComposeResult:
        yield Header(show_clock=False)
        with Horizontal(id="top"):
            yield MapView(id="map")
            with Vertical(id="side"):
                yield CostMatrix(id="costs")
                yield EventLog(id="log", clock=self._clock)
        yield FleetTable(id="fleet")
        yield Footer()

    def on_mount(self) -> None:
        self.query_one(MapView).border_title = "Map"
        self.query_one(CostMatrix).border_title = "Cost matrix"
        self.query_one(EventLog).border_title = "Events"
        self.query_one(FleetTable).border_title = "Fleet"
        self.query_one(MapView).focus()
        if self.mission_path:
            self.controller.open_mission(self.mission_path)
        self.controller.connect()

    def on_unmount(self) -> None:
        self.controller.close()

    # -- messages from the controller ---------------------------------------------------
    def on_mission_loaded(self, message: MissionLoaded) -> None:
        m = message.mission
        self.mission_path = str(m.path)
        self.sub_title = f"{m.name} · {len(m.agents)} agents · {len(m.goals)} goals"
        self.query_one(MapView).set_model(message.map_model, [a.id for a in m.agents])
        self.query_one(FleetTable).set_agents([a.id for a in m.agents])
        self.query_one(CostMatrix).show(None)

    def on_plan_ready(self, message: PlanReady) -> None:
        self.query_one(CostMatrix).show(message.plan, message.objective)
        self.query_one(MapView).set_plan(message.plan)

    def on_telemetry(self, message: Telemetry) -> None:
        self.query_one(FleetTable).update_vehicles(message.vehicles)
        self.query_one(MapView).set_vehicles(message.vehicles)

    def on_log_lines(self, message: LogLines) -> None:
        log = self.query_one(EventLog)
        for entry in message.entries:
            log.add(entry)

    def on_action_finished(self, message: ActionFinished) -> None:
        self.history.append((message.action, message.ok, message.detail))

    # -- actions ------------------------------------------------------------------------
    def action_plan(self) -> None:
        """Cost matrix, assignment and paths with the current objective."""
        self.controller.plan_mission()

    def action_assign(self, objective: Objective) -> None:
        """Assign with the given objective (sum or bottleneck)."""
        self.controller.plan_mission(objective)

    def action_replan(self) -> None:
        """Plan and assign again from the vehicles' current positions."""
        self.controller.plan_mission(from_current=True)

    def action_upload(self) -> None:
        """Upload each vehicle's mission."""
        self.controller.command("upload")

    def action_go(self) -> None:
        """Arm, take off and start the missions."""
        self.controller.command("go")

    def action_hold(self) -> None:
        """Every vehicle holds."""
        self.controller.command("hold")

    def action_rtl(self) -> None:
        """Every vehicle returns to launch."""
        self.controller.command("return_to_launch")

    def action_land(self) -> None:
        """Every vehicle lands."""
        self.controller.command("land")

    def action_abort(self) -> None:
        """Ask, then stop every mission and land."""

        def answered(yes: bool | None) -> None:
            if yes:
                self.controller.command("abort")
            else:
                self.query_one(EventLog).add(LogEntry("info", "abort all: cancelled"))

        count = len(self.controller.latest)
        self.push_screen(ConfirmAbort(count), answered)

    def action_request_quit(self) -> None:
        """Quit; asks first while vehicles are armed."""
        armed = sum(1 for v in self.controller.latest if v.armed)
        if not armed:
            self.exit(0)
            return

        def answered(yes: bool | None) -> None:
            if yes:
                self.exit(0)

        self.push_screen(ConfirmQuit(armed, self.controller.embedded), answered)

    def action_open(self) -> None:
        """Ask for another mission file and load it."""

        def answered(path: str | None) -> None:
            if path:
                self.controller.open_mission(path)

        self.push_screen(OpenMission(self.mission_path), answered)
