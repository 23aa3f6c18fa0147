"""The operator console: map, fleet table, cost matrix and event log, with the fleet's actions."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from contextlib import suppress
from pathlib import Path
from typing import ClassVar

from textual.app import App, ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.css.query import NoMatches
from textual.widgets import Footer, Header

from gcs.mission.spec import Objective
from gcs.tui.backend import FleetBackend
from gcs.tui.commands import FleetCommands
from gcs.tui.confirm import ConfirmAbort, ConfirmAbortVehicle, ConfirmQuit, OpenMission
from gcs.tui.controller import Controller
from gcs.tui.messages import (
    ActionFinished,
    LogLines,
    MissionLoaded,
    PlanReady,
    RoutesReady,
    Telemetry,
)
from gcs.tui.view_models import LogEntry, VehicleView
from gcs.tui.widgets.cost_matrix import CostMatrix
from gcs.tui.widgets.event_log import EventLog
from gcs.tui.widgets.fleet_table import FleetTable
from gcs.tui.widgets.map_view import MapView


class GcsApp(App[int]):
    """``gcs tui``: one screen to plan, assign, upload and fly the fleet."""

    CSS_PATH = "app.tcss"
    AUTO_FOCUS = "#map"
    """The map has the keys first; the fleet table only when the operator selects (f)."""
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
        Binding("H", "vehicle('hold')", "Hold one", show=False),
        Binding("T", "vehicle('rtl')", "RTL one", show=False),
        Binding("L", "vehicle('land')", "Land one", show=False),
        Binding("X", "abort_vehicle", "Abort one", show=False),
        Binding("o", "open", "Open", show=False),
        Binding("q", "request_quit", "Quit"),
        Binding("f", "select_vehicle", "Vehicle"),  # after Quit: at 80 columns it is cut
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
        self._signal_loop: asyncio.AbstractEventLoop | None = None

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
        self._signal_loop = asyncio.get_running_loop()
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

    def exit_on_signal(self, signum: int) -> None:
        """SIGTERM or SIGHUP (installed by :mod:`gcs.cli.tui`, called in the main thread):
        quit as ``q`` does, from the app's event loop (before it runs: KeyboardInterrupt)."""
        loop = self._signal_loop
        if loop is None or loop.is_closed():
            raise KeyboardInterrupt(signum)
        loop.call_soon_threadsafe(self.exit, None, 128 + signum)

    # -- messages from the controller ---------------------------------------------------
    def on_mission_loaded(self, message: MissionLoaded) -> None:
        m = message.mission
        self.mission_path = str(m.path)
        self.sub_title = f"{m.name} · {len(m.agents)} agents · {len(m.goals)} goals"
        self.query_one(MapView).set_model(message.map_model, [a.id for a in m.agents])
        self.query_one(FleetTable).set_agents([a.id for a in m.agents])
        self.query_one(CostMatrix).show(None)

    def on_plan_ready(self, message: PlanReady) -> None:
        with suppress(NoMatches):  # a worker's late message while the app shuts down
            self.query_one(CostMatrix).show(message.plan, message.objective)
            self.query_one(MapView).set_plan(message.plan)

    def on_routes_ready(self, message: RoutesReady) -> None:
        with suppress(NoMatches):
            agents = self.query_one(MapView).agents
            self.query_one(CostMatrix).show_routes(message.routes, agents)
            self.query_one(MapView).set_routes(message.routes)

    def on_telemetry(self, message: Telemetry) -> None:
        with suppress(NoMatches):
            self.query_one(FleetTable).update_vehicles(message.vehicles)
            self.query_one(MapView).set_vehicles(message.vehicles)

    def on_log_lines(self, message: LogLines) -> None:
        with suppress(NoMatches):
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
        """Re-assign the open goals in flight, from where the vehicles are now (a routes
        mission: re-route the goals left, the flying vehicles from where they hold)."""
        self.controller.replan()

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

    def action_select_vehicle(self) -> None:
        """Focus the fleet table: arrows choose the vehicle the one-vehicle keys act on."""
        self.query_one(FleetTable).focus()

    def _selected(self) -> VehicleView | None:
        """The vehicle of the fleet table's selected row (None, and said so, if none)."""
        sysid = self.query_one(FleetTable).selected_sysid()
        vehicle = next((v for v in self.controller.latest if v.sysid == sysid), None)
        if vehicle is None:
            text = "no vehicle selected: f, then the arrows, chooses one in the fleet table"
            self.query_one(EventLog).add(LogEntry("warn", text))
        return vehicle

    def action_vehicle(self, action: str) -> None:
        """Hold, return to launch or land the selected vehicle only."""
        v = self._selected()
        if v is not None:
            self.controller.vehicle_command(action, v.sysid, v.agent)

    def action_abort_vehicle(self) -> None:
        """Ask, then stop the selected vehicle's mission and land it."""
        v = self._selected()
        if v is None:
            return
        name = v.agent or f"system id {v.sysid}"

        def answered(yes: bool | None) -> None:
            if yes:
                self.controller.vehicle_command("abort", v.sysid, v.agent)
            else:
                self.query_one(EventLog).add(LogEntry("info", f"abort {name}: cancelled"))

        self.push_screen(ConfirmAbortVehicle(name, v.sysid), answered)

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
