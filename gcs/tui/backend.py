"""What the TUI needs from the ground-station core's link side, as one small protocol.

:mod:`gcs.tui.core_adapter` implements it over the real core (link layer, fleet, simulator
launcher). Every method may block (MAVLink round trips) and is called from a worker thread;
every failure is raised as a :class:`gcs.errors.GcsError`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal, Protocol

from gcs.mission.spec import Mission, Objective
from gcs.planning.plan_types import PlanResult
from gcs.routing.mission_plan import RoutePlan
from gcs.routing.route_deconflict import RouteDeconfliction
from gcs.tui.view_models import LogEntry, RoutesModel, VehicleView

LogSink = Callable[[LogEntry], None]
"""Thread-safe callback for progress lines and vehicle events."""
VehicleAction = Literal["hold", "rtl", "land"]
"""What one vehicle can be told (the TUI's abort of one vehicle is land)."""


class FleetBackend(Protocol):
    """The vehicles, as the TUI drives them."""

    @property
    def embedded(self) -> bool:
        """True when the backend started the simulator itself (it stops with the console)."""

    def start(self, log: LogSink) -> None:
        """Start the simulator if embedded, connect and wait for every vehicle."""

    def adopt_mission(self, mission: Mission) -> None:
        """Fly another mission with the connected vehicles; GcsError if they do not match it."""

    def vehicles(self) -> list[VehicleView]:
        """The current state of every known vehicle (cheap, non-blocking)."""

    def drain_events(self) -> list[LogEntry]:
        """Vehicle events since the last call: STATUSTEXT, links lost and back, crashes."""

    def upload(self, plan: PlanResult, log: LogSink) -> str:
        """Upload each assigned agent's path to its vehicle; returns a one-line result."""

    def upload_routes(self, plan: RoutePlan, schedule: RouteDeconfliction, log: LogSink) -> str:
        """A routes mission: upload each vehicle's route (with its start delay) as one
        mission; returns a one-line result."""

    def reroute(self, log: LogSink) -> tuple[RoutesModel, str]:
        """A routes mission: route the goals left unserved again among the usable vehicles,
        from where they stand or hold (those in the air are paused first), and fly them;
        returns the new routes and a one-line result."""

    def replan(self, objective: Objective, log: LogSink) -> tuple[PlanResult, str]:
        """Re-assign the open goals in flight from where the vehicles are, with the given
        objective (the core's re-assignment, recorded as such); returns the new plan and a
        one-line result."""

    def go(self, log: LogSink) -> str:
        """Arm, take off and start every uploaded mission together."""

    def hold(self, log: LogSink) -> str:
        """Every vehicle holds where it is."""

    def return_to_launch(self, log: LogSink) -> str:
        """Every vehicle returns to its launch point."""

    def land(self, log: LogSink) -> str:
        """Every vehicle lands where it is."""

    def abort(self, log: LogSink) -> str:
        """Stop every mission (hold) and land every vehicle now."""

    def command_vehicle(self, sysid: int, action: VehicleAction, log: LogSink) -> str:
        """One command to one vehicle; returns its answer, raises GcsError if it denies it
        (naming the MAV_RESULT) or does not answer."""

    def close(self) -> None:
        """Disconnect, and stop the simulator if this backend started it."""
