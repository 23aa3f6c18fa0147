"""Messages that carry telemetry and results from the controller's workers to the widgets."""

from __future__ import annotations

from textual.message import Message

from gcs.mission.spec import Mission
from gcs.planning.plan_types import PlanResult
from gcs.tui.view_models import LogEntry, MapModel, RoutesModel, VehicleView


class MissionLoaded(Message):
    """A mission file was read and its map built."""

    def __init__(self, mission: Mission, map_model: MapModel) -> None:
        super().__init__()
        self.mission = mission
        self.map_model = map_model


class PlanReady(Message):
    """Planning (or re-assignment) finished."""

    def __init__(self, plan: PlanResult, objective: str) -> None:
        super().__init__()
        self.plan = plan
        self.objective = objective


class RoutesReady(Message):
    """A routes mission was planned (or re-routed): every vehicle's route."""

    def __init__(self, routes: RoutesModel) -> None:
        super().__init__()
        self.routes = routes


class Telemetry(Message):
    """The latest snapshot of every vehicle (sent at the controller's refresh rate)."""

    def __init__(self, vehicles: tuple[VehicleView, ...]) -> None:
        super().__init__()
        self.vehicles = vehicles


class LogLines(Message):
    """Lines for the event log (progress, results, STATUSTEXT, warnings, errors)."""

    def __init__(self, entries: tuple[LogEntry, ...]) -> None:
        super().__init__()
        self.entries = entries


class ActionFinished(Message):
    """An operator action ended, successfully or not."""

    def __init__(self, action: str, ok: bool, detail: str = "") -> None:
        super().__init__()
        self.action = action
        self.ok = ok
        self.detail = detail
