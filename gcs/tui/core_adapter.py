"""The TUI's backend over the real ground-station core (:class:`gcs.core.fleet.FleetCore`).

Turns core events into log lines, core state into :class:`VehicleView` rows, and starts the
embedded simulator (:mod:`gcs.run.sim_launcher`) when no ``--connect`` URL is given.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcs.core import events as ev
from gcs.core.fleet import FleetCore, expected_sysids
from gcs.core.route_missions import PlannedRoutes
from gcs.errors import LinkError
from gcs.link.fleet_link import FleetLink
from gcs.mission.spec import Mission, Objective
from gcs.planning.plan_types import PlanResult
from gcs.routing.mission_plan import RoutePlan
from gcs.routing.route_deconflict import RouteDeconfliction
from gcs.signing.key import SigningKey
from gcs.tui.backend import LogSink, VehicleAction
from gcs.tui.core_events import entry_of, outcome_entry
from gcs.tui.route_plan import routes_model
from gcs.tui.view_models import PREDICTION_FRESH_S, LogEntry, RoutesModel, VehicleView

if TYPE_CHECKING:
    from gcs.core.link_port import LinkPort

CONNECT_TIMEOUT_S = 30.0
EMBEDDED_CONNECT_TIMEOUT_S = 120.0
"""The first start of sitl-sim may build the NMPC solver (about a minute)."""


class CoreBackend:
    """:class:`gcs.tui.backend.FleetBackend` over FleetCore, the link layer and sitl-sim."""

    def __init__(
        self,
        mission: Mission,
        *,
        connect: str | None,
        speed: float = 1.0,
        port_offset: int | None = None,
        log_dir: Path | None = None,
        signing_key: SigningKey | None = None,
    ) -> None:
        self.mission = mission
        self.signing_key = signing_key
        """Signs everything sent (MAVLink 2); the embedded simulator gets the same key file."""
        self.connect_url = connect
        self.speed = speed
        self.port_offset = port_offset
        """None: a free, locked port block (never 0: PX4 SITL's own), so TUIs, tests and a
        real PX4 SITL run side by side."""
        self.log_dir = log_dir
        self.core = FleetCore(mission)
        self.core.bus.subscribe(self._on_event)
        self.sim: Any = None
        self._events: deque[LogEntry] = deque(maxlen=1000)
        self._lock = threading.Lock()
        self._closed = False
        self._outcome_told = True
        """The outcome of the flight started last was logged (or none was started)."""

    @property
    def embedded(self) -> bool:
        """True when this backend starts (and stops) the simulator."""
        return self.connect_url is None

    # -- lifecycle ----------------------------------------------------------------------
    def start(self, log: LogSink) -> None:
        """Start sitl-sim unless connecting to running vehicles, then wait for them."""
        sim_alive: Callable[[], None] | None = None
        if self.connect_url is None:
            from gcs.run.sim_launcher import reserve_ports, start_simulator

            n = len(self.mission.agents)
            ports = reserve_ports(n, self.port_offset)
            log(LogEntry("info", f"starting sitl-sim for {n} agents at speed {self.speed:g}, "
                                 f"port offset {ports.offset} ..."))  # fmt: skip
            self.sim = start_simulator(
                self.mission,
                speed=self.speed,
                ports=ports,
                log_dir=self.log_dir,
                on_line=lambda line: self._events.append(LogEntry("info", f"sitl-sim: {line}")),
                extra_args=self._sim_signing_args(),
            )
            if self._closed:  # closed while starting: do not leave it running
                self.sim.stop()
                raise LinkError("closed while starting the simulator")
            urls = self.sim.urls
            sim_alive = self.sim.check_alive
            timeout_s = EMBEDDED_CONNECT_TIMEOUT_S
        else:
            urls = [u.strip() for u in self.connect_url.split(",")]
            timeout_s = CONNECT_TIMEOUT_S
        log(LogEntry("info", f"waiting for vehicles on {', '.join(urls)} ..."))

        def poll() -> None:
            if self._closed:  # the operator quit while we wait: stop waiting at once
                raise LinkError("closed while waiting for vehicles")
            if sim_alive is not None:
                sim_alive()

        geo = self.mission.world.geo_origin
        link = FleetLink(urls, geo, signing_key=self.signing_key, on_warning=self.core.link_warning)
        self.core.attach(link, timeout_s, poll=poll)

    def _sim_signing_args(self) -> list[str] | None:
        key = self.signing_key
        return ["--signing-key-file", key.source] if key is not None else None

    def close(self) -> None:
        """Close the link and stop the simulator (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            self.core.close()
        finally:
            if self.sim is not None:
                self.sim.stop()

    def adopt_mission(self, mission: Mission) -> None:
        """Switch to another mission for the same fleet (same agents and system ids)."""
        if mission == self.mission:
            return
        old, new = expected_sysids(self.mission), expected_sysids(mission)
        if old != new:
            raise LinkError(
                f"{mission.path} needs vehicles {new}, but {old} are connected: "
                f"restart gcs tui with {mission.path}"
            )
        if self.sim is not None and mission.world != self.mission.world:
            raise LinkError(
                f"the embedded simulator flies the world of {self.mission.path}: "
                f"restart gcs tui with {mission.path}"
            )
        agents = {a.id: a for a in mission.agents}
        self.core.clear_routes()
        self.mission = self.core.mission = mission
        for aid, run in self.core.runs.items():
            run.agent = agents[aid]
            run.goal = run.path = run.mission = None

    # -- state --------------------------------------------------------------------------
    def vehicles(self) -> list[VehicleView]:
        """Poll the core once (events, goal and landing watch) and read every vehicle; while a
        re-plan runs (it holds the lock) the rows still come from the link's live state."""
        link = self.core.link
        if link is None:
            return []
        if self._lock.acquire(blocking=False):  # a re-plan holds it: show the link's state
            try:
                self.core.poll()
                self._tell_outcome()
            finally:
                self._lock.release()
        out = []
        routes = self.core.route_service
        goal_m = {g.id: g.position_m for g in self.mission.goals}
        for aid, run in self.core.runs.items():
            snap = link.snapshot(run.sysid)
            battery = snap.battery_remaining_pct
            d = run.goal_distance_m if run.goal_reached else run.distance_to_go
            dist = d if run.assigned and math.isfinite(d) else None
            goal = run.goal.id if run.goal is not None else None
            route = routes.route(aid) if routes is not None else ()
            served = routes.served_by(aid) if routes is not None else ()
            ahead = [g for g in route if g not in routes.served] if routes is not None else []
            if ahead:  # a route under way: its next goal and the straight distance to it
                goal = ahead[0]
                p = snap.p_world_m
                dist = math.dist(p, goal_m[goal]) if p is not None else None
            out.append(
                VehicleView(
                    sysid=run.sysid,
                    agent=aid,
                    mode=snap.mode,
                    armed=snap.armed,
                    battery_pct=float(battery) if battery >= 0 else None,
                    p_world_m=snap.p_world_m,
                    goal=goal,
                    dist_to_go_m=dist,
                    link_age_s=snap.age_s(),
                    landed=snap.on_ground,
                    crashed=run.crashed or snap.crashed,
                    goal_reached=run.goal_reached,
                    predicted_m=(
                        snap.predicted_world_m
                        if snap.prediction_age_s() <= PREDICTION_FRESH_S
                        else ()
                    ),
                    served=served,
                    route_len=len(set(route) | set(served)),
                )
            )
        return out

    def _tell_outcome(self) -> None:
        """Once every vehicle of the flight started last is done: its typed outcome, once."""
        if self._outcome_told or not self.core.done():
            return
        self._outcome_told = True
        self._events.append(outcome_entry(self.core.outcome()))

    def drain_events(self) -> list[LogEntry]:
        """Log lines of the core events since the last call."""
        out = []
        while self._events:
            out.append(self._events.popleft())
        return out

    def _on_event(self, event: ev.Event) -> None:
        entry = entry_of(event)
        if entry is not None:
            self._events.append(entry)

    # -- actions ------------------------------------------------------------------------
    def upload(self, plan: PlanResult, log: LogSink) -> str:
        """Fresh flight watches, the plan adopted and every mission uploaded (on the ground:
        in flight, :meth:`replan` re-assigns the vehicles where they are)."""
        with self._lock:  # not while the telemetry thread polls the flight watches
            self._refuse_airborne()
            self.core.start_over()
            self.core.set_plan(plan)
        missions = self.core.missions()
        if not missions:
            raise LinkError("the plan assigns no vehicle")
        log(LogEntry("info", f"uploading {len(missions)} missions ..."))
        self.core.upload()
        return f"{len(missions)} missions accepted"

    def upload_routes(self, plan: RoutePlan, schedule: RouteDeconfliction, log: LogSink) -> str:
        """Fresh flight watches, the routes adopted (:meth:`FleetCore.set_routes`) and every
        route uploaded as one mission (on the ground only)."""
        with self._lock:
            self._refuse_airborne()
            self.core.start_over()
            self.core.set_routes(plan, schedule)
        missions = self.core.missions()
        if not missions:
            raise LinkError("no vehicle has a route")
        goals = sum(len(rl.goal_waypoints) for rl in schedule.routes.values())
        log(LogEntry("info", f"uploading {len(missions)} routes ({goals} goals) ..."))
        self.core.upload()
        return f"{len(missions)} routes accepted"

    def reroute(self, log: LogSink) -> tuple[RoutesModel, str]:
        """The goals left unserved routed again among the usable vehicles, those in the air
        paused and re-routed from where they hold (:meth:`FleetCore.reroute`), uploaded and
        flown; LinkError when nothing was (the log's alert says why)."""
        routes = self.core.route_service
        if routes is None:
            raise LinkError("nothing to re-route: upload routes (u) and fly them (g) first")
        left = routes.unserved()
        if not left:
            raise LinkError("every goal of the routes is served")
        log(LogEntry("info", f"re-routing {len(left)} goals: {', '.join(left)} ..."))
        with self._lock:
            dec = self.core.reroute("operator re-route")
        if dec is None or self.core.last_reroute is None:
            raise LinkError("no new route (see the alert above)")
        self._outcome_told = False
        plan, flown, rest = self.core.last_reroute
        model = routes_model(PlannedRoutes(plan, flown), rest)
        return model, f"{len(dec.routes)} vehicles fly the {len(left)} goals left"

    def replan(self, objective: Objective, log: LogSink) -> tuple[PlanResult, str]:
        """The core's in-flight re-assignment (:meth:`FleetCore.operator_replan`): open goals
        planned from where the vehicles are, new missions uploaded and flown on, recorded."""
        if self.core.route_service is not None:
            raise LinkError("the vehicles fly routes: R re-routes the goals left")
        with self._lock:  # the flight watches do not move while they are re-assigned
            re = self.core.operator_replan(objective)
        assert re.plan is not None
        pairs = ", ".join(f"{a}-{g}" for a, g in re.new_assignment.items())
        return re.plan, f"{pairs}; total {re.total_cost:.4f}"

    def _refuse_airborne(self) -> None:
        """LinkError when a vehicle is in the air (a new upload is for the ground)."""
        link = self.core.link
        up = [r.agent.id for r in self.core.runs.values() if link and _airborne(link, r.sysid)]
        if up:
            again = (
                "R re-routes them in flight"
                if self.core.route_service
                else ("re-plan (R) re-assigns them in flight")
            )
            raise LinkError(f"{', '.join(up)} in the air: {again}")

    def go(self, log: LogSink) -> str:
        """Arm and start every uploaded mission together."""
        missions = self.core.missions()
        if not missions:
            raise LinkError("nothing uploaded yet: upload first (u)")
        log(LogEntry("info", f"arming {len(missions)} vehicles and starting their missions ..."))
        self.core.go()
        self._outcome_told = False
        return f"{len(missions)} vehicles started"

    def hold(self, log: LogSink) -> str:
        """Every flying vehicle holds."""
        self.core.hold_all()
        return "hold sent"

    def return_to_launch(self, log: LogSink) -> str:
        """Every flying vehicle returns to launch."""
        self.core.rtl_all()
        return "return to launch sent"

    def land(self, log: LogSink) -> str:
        """Every flying vehicle lands."""
        self.core.land_all()
        return "land sent"

    def abort(self, log: LogSink) -> str:
        """Hold, then land every flying vehicle."""
        self.core.abort()
        return "every vehicle told to hold and land"

    def command_vehicle(self, sysid: int, action: VehicleAction, log: LogSink) -> str:
        """One command to one vehicle (:meth:`FleetCore.command_vehicle`); raises
        CommandDenied naming the MAV_RESULT, or LinkError when the vehicle does not answer."""
        agent = next((a for a, r in self.core.runs.items() if r.sysid == sysid), None)
        if agent is None:
            raise LinkError(f"no agent flies system id {sysid}")
        log(LogEntry("info", f"{agent}: {VEHICLE_SENT[action]} sent", sysid))
        self.core.command_vehicle(agent, action)
        return f"accepted by system id {sysid}"


VEHICLE_SENT: dict[VehicleAction, str] = {
    "hold": "MAV_CMD_DO_SET_MODE AUTO.LOITER (hold)",
    "rtl": "MAV_CMD_NAV_RETURN_TO_LAUNCH",
    "land": "MAV_CMD_NAV_LAND",
}
"""What goes out for each per-vehicle action (as the event log says)."""


def _airborne(link: LinkPort, sysid: int) -> bool:
    return sysid in link.sysids() and not link.snapshot(sysid).on_ground
