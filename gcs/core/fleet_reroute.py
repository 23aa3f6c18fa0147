"""Re-routing a routes mission after a loss (a mixin of :class:`gcs.core.fleet.FleetCore`).

When a vehicle is lost or crashes, the others fly their routes to the end. Then the goals
left unserved (the lost vehicle's, and any other) are routed again among the vehicles that
stand usable on the ground, from where they stand, with the flight time their batteries
have left and the time windows shifted to now (:func:`gcs.routing.remaining
.remaining_mission`); the new routes are deconflicted (wrecks and held vehicles are
obstacles), uploaded and flown, and watched like the first ones. Not yet: re-routing in the
air, while the others are still on their routes.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

from gcs.core import events as ev
from gcs.core.fleet_commands import FleetCommands
from gcs.core.route_missions import RouteMission, plan_flown_routes, route_mission
from gcs.errors import GcsError
from gcs.mission.spec import Mission, Vec3
from gcs.routing.mission_plan import RoutePlan
from gcs.routing.remaining import remaining_mission
from gcs.routing.route_deconflict import RouteDeconfliction

if TYPE_CHECKING:
    from gcs.core.monitor import VehicleRun
    from gcs.core.route_service import RouteService
    from gcs.planning.world import VoxelWorld


def endurance_left_s(run: VehicleRun, battery_pct: int) -> float:
    """The hover time a vehicle's battery has left: its endurance_s times the charge it
    reports (BATTERY_STATUS / SYS_STATUS), else its endurance_s less the time it flew."""
    full = run.agent.endurance_s
    if battery_pct >= 0 and math.isfinite(full):
        return full * battery_pct / 100.0
    return max(0.0, full - (run.flight_time_s or 0.0))


class FleetReroute(FleetCommands):
    """Re-routing after a loss (its state lives in FleetCore)."""

    reroutes: list[str]
    """Why each re-routing was made (in order)."""
    last_reroute: tuple[RoutePlan, RouteDeconfliction, Mission] | None = None
    """The latest re-routing's plan, its routes as flown and the mission it planned (the
    goals left, the vehicles where they stood)."""
    route_service: RouteService | None

    if TYPE_CHECKING:

        def world(self) -> VoxelWorld: ...

    def reroute(self, reason: str, *, deconflict: bool = True) -> RouteDeconfliction | None:
        """Route the unserved goals again among the usable vehicles on the ground and fly
        them; the new routes as flown, or None (an Alert says why) when there is nothing to
        fly."""
        routes, link = self.route_service, self.require_link()
        assert routes is not None
        open_ = routes.unserved()
        if not open_:
            return None
        starts: dict[str, Vec3] = {}
        parked: dict[str, Vec3] = {}
        left_s: dict[str, float] = {}
        elapsed_s = 0.0
        heard = set(link.sysids())
        for aid, run in self.runs.items():
            if run.sysid not in heard:
                continue
            snap = link.snapshot(run.sysid)
            if snap.p_world_m is None:
                continue
            if run.crashed or run.lost or run.held or not snap.on_ground:
                parked[aid] = snap.p_world_m
                continue
            starts[aid] = snap.p_world_m
            left_s[aid] = endurance_left_s(run, snap.battery_remaining_pct)
            t = routes.mission_time_s(aid, run.last_boot_s) if run.last_boot_s else None
            elapsed_s = max(elapsed_s, t or 0.0)
        if not starts:
            self.bus.emit(ev.Alert(message=f"{reason}: no usable vehicle to re-route"))
            return None
        rest = remaining_mission(self.mission, starts, open_, elapsed_s, left_s)
        if rest.too_late:
            late = ", ".join(rest.too_late)
            self.bus.emit(ev.Alert(message=f"{reason}: too late for {late} (latest_s passed)"))
        if not rest.mission.goals:
            return None
        try:
            planned = plan_flown_routes(
                rest.mission, self.world(), deconflict=deconflict, parked_m=parked
            )
            plan, dec = planned.plan, planned.schedule
        except GcsError as exc:
            self.bus.emit(ev.Alert(message=f"{reason}: re-routing failed: {exc}"))
            return None
        if dec.unresolved and deconflict:
            pairs = ", ".join(f"{c.a}-{c.b}" for c in dec.unresolved[:4])
            self.bus.emit(ev.Alert(message=f"{reason}: the new routes conflict ({pairs})"))
            return None
        new = {aid: route_mission(rl, rest.mission) for aid, rl in dec.routes.items()}
        if not new:
            self.bus.emit(ev.Alert(message=f"{reason}: no vehicle can serve {', '.join(open_)}"))
            return None
        self.for_each(list(new), lambda aid: self._fly_route(aid, new[aid]), "reroute")
        self.reroutes.append(reason)
        self.last_reroute = (plan, dec, rest.mission)
        self.bus.emit(
            ev.Rerouted(
                reason=reason,
                routes={a: tuple(s.goal for s in rm.stops) for a, rm in new.items()},
                unserved_goals=tuple(plan.goals[u.goal] for u in plan.solution.unserved)
                + rest.too_late,
            )
        )
        self.changed()
        return dec

    def _fly_route(self, aid: str, rm: RouteMission) -> None:
        """Upload one vehicle's new route, watch it, arm and start it; a vehicle that then
        fails to start is held (the flight does not wait for it)."""
        routes, link, run = self.route_service, self.require_link(), self.runs[aid]
        assert routes is not None
        retries = link.upload_mission(run.sysid, rm.mission.items)
        n = len(rm.mission.items)
        self.bus.emit(ev.MissionUploaded(agent=aid, sysid=run.sysid, items=n, retries=retries))
        now = time.monotonic()
        run.take_mission(rm.end, None, rm.mission, now)
        routes.assign(aid, rm.stops, now)
        try:
            self.arm_vehicle(link, aid)
            link.start_mission(run.sysid)
        except Exception:
            self.hold_for_good(aid, "did not start its new route: holding it")
            raise
