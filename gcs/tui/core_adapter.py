"""The TUI's backend over the real ground-station core (:class:`gcs.core.fleet.FleetCore`).

Turns core events into log lines, core state into :class:`VehicleView` rows, and starts the
embedded simulator (:mod:`gcs.sim_launcher`) when no ``--connect`` URL is given.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import replace
from typing import Any

from gcs.core import events as ev
from gcs.core.fleet import FleetCore
from gcs.errors import LinkError
from gcs.mission import Mission
from gcs.plan_types import PlanResult
from gcs.tui.backend import LogSink
from gcs.tui.view_models import LogEntry, LogLevel, VehicleView

CONNECT_TIMEOUT_S = 30.0
_SEVERITY_LEVEL: dict[int, LogLevel] = {0: "error", 1: "error", 2: "error", 3: "error", 4: "warn"}


def entry_of(event: ev.Event) -> LogEntry | None:
    """The log line of a core event (None for the ones the table already shows)."""
    if isinstance(event, ev.Info):
        return LogEntry("info", event.message)
    if isinstance(event, ev.Alert):
        return LogEntry("warn", event.message)
    if isinstance(event, ev.VehiclesConnected):
        pairs = ", ".join(f"{a}={s}" for a, s in event.sysid_of.items())
        return LogEntry("ok", f"vehicles connected: {pairs}")
    if isinstance(event, ev.MissionUploaded):
        text = f"{event.agent}: mission accepted, {event.items} items, {event.retries} retries"
        return LogEntry("ok", text, event.sysid)
    if isinstance(event, ev.CommandResult):
        level: LogLevel = "ok" if event.ok else "error"
        text = f"{event.agent}: {event.action} " + (
            "ok" if event.ok else f"failed: {event.message}"
        )
        return LogEntry(level, text, event.sysid)
    if isinstance(event, ev.GoalReached):
        return LogEntry("ok", f"{event.agent} reached {event.goal} ({event.distance_m:.2f} m)")
    if isinstance(event, ev.Landed):
        return LogEntry("ok", f"{event.agent} landed", event.sysid)
    if isinstance(event, ev.StatusText):
        severity: LogLevel = _SEVERITY_LEVEL.get(event.severity, "status")
        return LogEntry(severity, event.text, event.sysid)
    if isinstance(event, ev.VehicleCrashed):
        return LogEntry("error", f"{event.agent} CRASHED", event.sysid)
    if isinstance(event, ev.VehicleLost):
        return LogEntry("error", f"{event.agent}: link lost ({event.silent_s:.1f} s)", event.sysid)
    if isinstance(event, ev.FlightEnded):
        return LogEntry("ok" if event.success else "warn", f"flight ended: {event.reason}")
    return None


class CoreBackend:
    """:class:`gcs.tui.backend.FleetBackend` over FleetCore, the link layer and sitl-sim."""

    def __init__(self, mission: Mission, *, connect: str | None, speed: float = 1.0) -> None:
        self.mission = mission
        self.connect_url = connect
        self.speed = speed
        self.core = FleetCore(mission)
        self.core.bus.subscribe(self._on_event)
        self.sim: Any = None
        self._events: deque[LogEntry] = deque(maxlen=1000)
        self._lock = threading.Lock()
        self._closed = False

    # -- lifecycle ----------------------------------------------------------------------
    def start(self, log: LogSink) -> None:
        """Start sitl-sim unless connecting to running vehicles, then wait for them."""
        if self.connect_url is None:
            from gcs.sim_launcher import start_simulator

            log(LogEntry("info", f"starting sitl-sim for {len(self.mission.agents)} agents ..."))
            self.sim = start_simulator(self.mission, speed=self.speed)
            urls = list(self.sim.urls)
        else:
            urls = [self.connect_url]
        log(LogEntry("info", f"waiting for vehicles on {', '.join(urls)} ..."))
        self.core.connect(urls, CONNECT_TIMEOUT_S)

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

    # -- state --------------------------------------------------------------------------
    def vehicles(self) -> list[VehicleView]:
        """Poll the core once (events, goal and landing watch) and read every vehicle."""
        link = self.core.link
        if link is None:
            return []
        with self._lock:
            self.core.poll()
        out = []
        for aid, run in self.core.runs.items():
            snap = link.snapshot(run.sysid)
            battery = snap.battery_remaining_pct
            dist = (
                run.distance_to_go if run.assigned and math.isfinite(run.distance_to_go) else None
            )
            out.append(
                VehicleView(
                    sysid=run.sysid,
                    agent=aid,
                    mode=snap.mode,
                    armed=snap.armed,
                    battery_pct=float(battery) if battery >= 0 else None,
                    p_world_m=snap.p_world_m,
                    goal=run.goal.id if run.goal is not None else None,
                    dist_to_go_m=dist,
                    link_age_s=snap.age_s(),
                    landed=snap.on_ground,
                    crashed=run.crashed or snap.crashed,
                )
            )
        return out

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
        """Adopt the plan (re-plans: take off where the vehicle is) and upload every mission."""
        self._adopt(plan)
        missions = self.core.missions()
        if not missions:
            raise LinkError("the plan assigns no vehicle")
        log(LogEntry("info", f"uploading {len(missions)} missions ..."))
        self.core.upload()
        return f"{len(missions)} missions accepted"

    def _adopt(self, plan: PlanResult) -> None:
        """Missions start at each path's first waypoint (the current position after a re-plan)."""
        takeoff = self.mission.flight.takeoff_alt_m
        link = self.core.link
        for aid, run in self.core.runs.items():
            path = plan.paths.get(aid)
            original = next(a for a in self.mission.agents if a.id == aid)
            start = original.start_m
            if link is not None and path is not None:
                snap = link.snapshot(run.sysid)
                if snap.p_world_m is not None and not snap.on_ground:
                    x, y, z = snap.p_world_m
                    start = (x, y, z - takeoff)  # the take-off item lands where it hovers
            run.agent = replace(original, start_m=start)
        self.core.set_plan(plan)

    def go(self, log: LogSink) -> str:
        """Arm and start every uploaded mission together."""
        missions = self.core.missions()
        if not missions:
            raise LinkError("nothing uploaded yet: upload first (u)")
        log(LogEntry("info", f"arming {len(missions)} vehicles and starting their missions ..."))
        self.core.go()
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
