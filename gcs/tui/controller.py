"""The only place the TUI calls the ground-station core.

Slow work (loading a map, planning, every MAVLink round trip) runs in Textual thread workers;
results come back to the widgets as messages (:mod:`gcs.tui.messages`). Widgets never see
sockets, pymavlink or planner internals.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from textual.app import App
from textual.message import Message

from gcs.core.route_missions import PlannedRoutes, plan_flown_routes
from gcs.errors import GcsError
from gcs.mission.spec import Mission, Objective, load_mission
from gcs.planning.deconflict.schedule import Deconfliction
from gcs.planning.plan_types import PlanResult
from gcs.tui.backend import FleetBackend, VehicleAction
from gcs.tui.messages import (
    ActionFinished,
    LogLines,
    MissionLoaded,
    PlanReady,
    RoutesReady,
    Telemetry,
)
from gcs.tui.route_plan import routes_line, routes_model
from gcs.tui.view_models import LogEntry, LogLevel, MapModel, VehicleView

TELEMETRY_PERIOD_S = 0.2
"""Widgets are refreshed at 5 Hz whatever the vehicles stream."""

LINK_ACTIONS = {
    "upload": "upload",
    "go": "go",
    "hold": "hold",
    "return_to_launch": "return to launch",
    "land": "land",
    "abort": "abort all",
}
"""Backend method -> the action's name in the log."""
SAFETY_ACTIONS = ("hold", "return_to_launch", "land", "abort")
VEHICLE_ACTIONS: dict[str, tuple[str, VehicleAction]] = {
    "hold": ("hold", "hold"),
    "rtl": ("return to launch", "rtl"),
    "land": ("land", "land"),
    "abort": ("abort", "land"),
}
"""Per-vehicle action -> (its name in the log, what the vehicle is sent)."""
ROUTING_PROGRESS_S = 1.0
"""Least time between two progress lines of the routing solver, s."""


def map_model_of(mission: Mission) -> MapModel:
    """The map view's model of a mission's world (built by the planner's VoxelWorld)."""
    from gcs.planning.world import VoxelWorld

    world = VoxelWorld.from_spec(mission.world)
    return MapModel(
        occupancy=world.occupancy,
        origin_m=world.origin_m,
        resolution_m=world.resolution_m,
        starts_m={a.id: a.start_m for a in mission.agents},
        goals_m={g.id: g.position_m for g in mission.goals},
    )


def plan_for(mission: Mission, objective: Objective) -> PlanResult:
    """Full cost matrix, assignment with the given objective and paths (as ``gcs plan``).

    Goals nobody can reach are left unserved (and shown so) rather than failing the plan.
    """
    from gcs.planning.plan import plan_mission

    m = replace(mission, planner=replace(mission.planner, objective=objective))
    return plan_mission(m, full_matrix=True, allow_partial=True)


def schedule_line(dec: Deconfliction) -> str:
    """The schedule in one line: who waits how long on its pad, and the predicted separation."""
    waits = [f"{a} +{s.start_delay_s:.1f} s" for a, s in dec.schedule.items() if s.start_delay_s]
    when = "schedule: " + (", ".join(waits) + ", the others at once" if waits else "all at once")
    if not dec.enabled:
        when = "NOT deconflicted (--no-deconflict)"
    left = f"; {len(dec.unresolved)} conflict(s) NOT resolved" if dec.unresolved else ""
    return (
        f"{when}; predicted minimum separation {dec.predicted_min_separation_m:.2f} m "
        f"(separation_m {dec.separation_m:g} m){left}"
    )


class Controller:
    """Owns the mission, the plan and the backend; runs every action in a worker."""

    def __init__(self, app: App[Any], backend: FleetBackend | None) -> None:
        self.app = app
        self.backend = backend
        self.mission: Mission | None = None
        self.plan: PlanResult | None = None
        self.routes: PlannedRoutes | None = None
        """The plan of a routes mission (``plan`` stays None then)."""
        self.objective: Objective = "sum"
        self.plan_flying = False
        """The plan shown is an in-flight re-plan: the core uploaded and flies it already."""
        self.connected = False
        self.latest: tuple[VehicleView, ...] = ()
        self._busy = threading.Lock()
        self._stop = threading.Event()

    # -- plumbing -----------------------------------------------------------------------
    def post(self, message: Message) -> None:
        """Thread-safe delivery to the app."""
        self.app.post_message(message)

    def log(self, level: LogLevel, text: str, sysid: int | None = None) -> None:
        """Thread-safe log line."""
        self.post(LogLines((LogEntry(level, text, sysid),)))

    def _sink(self, entry: LogEntry) -> None:
        self.post(LogLines((entry,)))

    def _run(self, name: str, fn: Callable[[], str | None], exclusive: bool = True) -> None:
        """Run fn in a thread worker; log its start, result or error, post ActionFinished."""

        def body() -> None:
            if exclusive and not self._busy.acquire(blocking=False):
                self.log("warn", f"{name}: busy, another action is still running")
                self.post(ActionFinished(name, False, "busy"))
                return
            t0 = time.monotonic()
            try:
                detail = fn() or ""
            except GcsError as exc:
                self.log("error", f"{name} failed: {exc}")
                self.post(ActionFinished(name, False, str(exc)))
            except Exception as exc:  # a bug must not take the console (and the fleet) down
                self.log("error", f"{name} failed: {type(exc).__name__}: {exc}")
                self.post(ActionFinished(name, False, str(exc)))
            else:
                took = time.monotonic() - t0
                self.log("ok", f"{name}: {detail} ({took:.2f} s)" if detail else f"{name}: done")
                self.post(ActionFinished(name, True, detail))
            finally:
                if exclusive:
                    self._busy.release()

        self.app.run_worker(body, name=name, group=name, thread=True, exit_on_error=False)

    # -- mission and planning -----------------------------------------------------------
    def open_mission(self, path: str | Path) -> None:
        """Load a mission file and build its map."""

        def job() -> str:
            self.log("info", f"open: reading {path}")
            mission = load_mission(path)
            if self.backend is not None and self.mission is not None:
                self.backend.adopt_mission(mission)
            model = map_model_of(mission)
            self.mission, self.plan, self.routes = mission, None, None
            self.objective = mission.planner.objective
            self.post(MissionLoaded(mission, model))
            nx, ny, nz = model.shape
            counts = f"{len(mission.agents)} agents, {len(mission.goals)} goals"
            return f"{mission.name}: {counts}, {nx}x{ny}x{nz} voxels"

        self._run("open", job)

    def plan_mission(self, objective: Objective | None = None) -> None:
        """Plan and assign from the mission's start positions."""
        name = "assign" if objective else "plan"

        def job() -> str:
            mission = self._need_mission()
            if mission.planner.assignment == "routes":
                return self._plan_routes(mission, objective)
            obj: Objective = objective or self.objective
            self.log("info", f"{name}: D*+ costs and {obj} assignment ...")
            plan = plan_for(mission, obj)
            self.plan, self.objective, self.plan_flying = plan, obj, False
            self.post(PlanReady(plan, obj))
            return self._summary(name, plan)

        self._run(name, job)

    def _plan_routes(self, mission: Mission, objective: Objective | None) -> str:
        """Plan a routes mission (its objective is the file's: a and b do not apply)."""
        from gcs.planning.world import VoxelWorld

        if objective is not None:
            raise GcsError(
                f"a routes mission's objective is planner.objective in {mission.path} "
                f"({mission.planner.objective}): p plans it"
            )
        limit_s = mission.planner.time_limit_s
        self.log("info", f"plan: D*+ costs between all points, routes (limit {limit_s:g} s) ...")
        last = [time.monotonic()]

        def progress(cost_s: float) -> None:
            if time.monotonic() - last[0] >= ROUTING_PROGRESS_S:
                last[0] = time.monotonic()
                self.log("info", f"routing: best objective {cost_s:.1f} s")

        planned = plan_flown_routes(mission, VoxelWorld.from_spec(mission.world), progress)
        model = routes_model(planned, mission)
        self.routes, self.plan, self.plan_flying = planned, None, False
        self.post(RoutesReady(model))
        for goal, why in model.unserved:
            self.log("warn", f"plan: no route serves {goal} ({why})")
        if model.conflicts_left:
            self.log("error", "plan: the start delays leave conflicts: upload is refused")
        return routes_line(model)

    def replan(self) -> None:
        """The core's in-flight re-assignment from where the vehicles are, with the objective
        of the last plan (the core uploads and flies the new missions itself); for a routes
        mission, the unserved goals re-routed (the flying vehicles from where they hold)."""
        if self.mission is not None and self.mission.planner.assignment == "routes":

            def reroute() -> str:
                model, detail = self._need_backend().reroute(self._sink)
                self.post(RoutesReady(model))
                return detail

            self._run("re-route", reroute)
            return

        def job() -> str:
            backend, obj = self._need_backend(), self.objective
            self.log("info", f"re-plan: open goals from where the vehicles are, {obj} ...")
            plan, detail = backend.replan(obj, self._sink)
            self.plan, self.plan_flying = plan, True
            self.post(PlanReady(plan, obj))
            self._summary("re-plan", plan)
            return detail

        self._run("re-plan", job)

    def _summary(self, name: str, plan: PlanResult) -> str:
        """Log unserved goals and idle agents; the pairs and total as one line."""
        a = plan.assignment
        if a.unserved_goals:
            unserved = ", ".join(plan.goals[j] for j in a.unserved_goals)
            self.log("warn", f"{name}: nobody serves {unserved}")
        if a.unassigned_agents:
            idle = ", ".join(plan.agents[i] for i in a.unassigned_agents)
            self.log("info", f"{name}: no goal for {idle}")
        dec = plan.deconfliction
        if dec is not None:
            self.log("info", f"{name}: {schedule_line(dec)}")
        pairs = ", ".join(f"{plan.agents[i]}-{plan.goals[j]}" for i, j in a.pairs)
        return f"{pairs}; total {a.total_cost:.4f}"

    def _need_mission(self) -> Mission:
        if self.mission is None:
            raise GcsError("no mission loaded (press o to open one)")
        return self.mission

    # -- vehicles -----------------------------------------------------------------------
    def connect(self) -> None:
        """Start the backend (simulator, link, discovery), then stream telemetry."""
        if self.backend is None:
            self.log("warn", "no vehicle link: planning only")
            return
        backend = self.backend

        def job() -> str:
            backend.start(self._sink)
            self.connected = True
            self._start_telemetry()
            return f"{len(backend.vehicles())} vehicles"

        self._run("connect", job, exclusive=False)

    def command(self, action: str) -> None:
        """Run one link action (upload, go, hold, return_to_launch, land, abort)."""
        assert action in LINK_ACTIONS, action
        label = LINK_ACTIONS[action]

        def job() -> str:
            backend = self._need_backend()
            self.log("info", f"{label} ...")
            if action == "upload" and self.routes is not None:
                if self.routes.schedule.unresolved:
                    raise GcsError("the routes' start delays leave conflicts: not uploaded")
                return backend.upload_routes(self.routes.plan, self.routes.schedule, self._sink)
            if action == "upload":
                if self.plan is None:
                    raise GcsError("nothing to upload: plan first (p)")
                if self.plan_flying:
                    raise GcsError("the re-plan is flown already: plan (p) for a new flight")
                return backend.upload(self.plan, self._sink)
            result: str = getattr(backend, action)(self._sink)
            return result

        # hold / land / abort never wait behind an upload
        self._run(label, job, exclusive=action not in SAFETY_ACTIONS)

    def vehicle_command(self, action: str, sysid: int, agent: str | None) -> None:
        """One command (hold, rtl, land or abort = land) to one vehicle; never waits
        behind another action. The log says what was sent and the vehicle's answer."""
        label, sent = VEHICLE_ACTIONS[action]
        name = f"{label} {agent or f'system id {sysid}'}"

        def job() -> str:
            return self._need_backend().command_vehicle(sysid, sent, self._sink)

        self._run(name, job, exclusive=False)

    @property
    def embedded(self) -> bool:
        """True when the backend started the simulator itself."""
        return self.backend is not None and self.backend.embedded

    def _need_backend(self) -> FleetBackend:
        if self.backend is None or not self.connected:
            raise GcsError("no vehicles connected")
        return self.backend

    def _start_telemetry(self) -> None:
        backend = self.backend
        assert backend is not None

        def loop() -> None:
            while not self._stop.wait(TELEMETRY_PERIOD_S):
                try:
                    views = tuple(self.enrich(backend.vehicles()))
                    events = tuple(backend.drain_events())
                except GcsError as exc:
                    self.log("error", f"telemetry: {exc}")
                    continue
                self.latest = views
                self.post(Telemetry(views))
                if events:
                    self.post(LogLines(events))

        self.app.run_worker(loop, name="telemetry", group="telemetry", thread=True)

    def enrich(self, views: Sequence[VehicleView]) -> list[VehicleView]:
        """Fill in goal and straight-line distance to go from the plan where the core has none."""
        if self.plan is None or self.mission is None:
            return list(views)
        goals = {g.id: g.position_m for g in self.mission.goals}
        out = []
        for v in views:
            goal = v.goal or (self.plan.goal_of(v.agent) if v.agent else None)
            dist = v.dist_to_go_m
            if dist is None and goal is not None and v.p_world_m is not None:
                dist = math.dist(v.p_world_m, goals[goal])
            out.append(replace(v, goal=goal, dist_to_go_m=dist))
        return out

    def close(self) -> None:
        """Stop the telemetry loop and the backend (and with it the simulator)."""
        self._stop.set()
        if self.backend is not None:
            try:
                self.backend.close()
            except GcsError as exc:
                self.log("error", f"close: {exc}")
