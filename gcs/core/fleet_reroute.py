"""Re-routing a routes mission after a loss (a mixin of :class:`gcs.core.fleet.FleetCore`).

The goals left unserved (the lost vehicle's, and any other) are routed again among the
usable vehicles, from where they are, with the flight time their batteries have left and the
time windows shifted to now (:func:`gcs.routing.remaining.remaining_mission`). In the air
(``gcs fly`` does this at a crash), the vehicles on their routes are paused first
(:mod:`gcs.core.reroute_pause`): they re-plan from where they hold, leave at once (a wait in
the air is a hover the battery pays), and their routes end back on their pads. Vehicles
landing now and vehicles standing still (wrecks, held vehicles) are obstacles. The new routes
are deconflicted, all uploaded, then started together, and watched like the first ones. A
vehicle whose upload fails is held and the goals are routed around it; when re-routing
fails, the paused vehicles resume the routes they had.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

from gcs.core import events as ev
from gcs.core.reroute_pause import ReroutePause
from gcs.core.route_missions import plan_flown_routes, route_mission
from gcs.errors import GcsError
from gcs.mission.spec import Mission, Vec3
from gcs.routing.mission_plan import RoutePlan
from gcs.routing.remaining import remaining_mission
from gcs.routing.route_deconflict import RouteDeconfliction

IN_AIR_LIMIT_S = 2.0
"""Longest routing search while vehicles hover for it, s (the mission's limit if lower)."""

if TYPE_CHECKING:
    from gcs.core.monitor import VehicleRun
    from gcs.core.route_service import RouteService
    from gcs.mission.items import MissionItem
    from gcs.planning.world import VoxelWorld


def endurance_left_s(run: VehicleRun, battery_pct: int) -> float:
    """The hover time a vehicle's battery has left: its endurance_s times the charge it
    reports (BATTERY_STATUS / SYS_STATUS), else its endurance_s less the time it flew."""
    full = run.agent.endurance_s
    if battery_pct >= 0 and math.isfinite(full):
        return full * battery_pct / 100.0
    return max(0.0, full - (run.flight_time_s or 0.0))


class FleetReroute(ReroutePause):
    """Re-routing after a loss (its state lives in FleetCore)."""

    reroutes: list[str]
    """Why each re-routing was made (in order)."""
    last_reroute: tuple[RoutePlan, RouteDeconfliction, Mission] | None = None
    """The latest re-routing's plan, its routes as flown and the mission it planned (the
    goals left, the vehicles where they stood)."""
    route_service: RouteService | None

    if TYPE_CHECKING:

        def world(self) -> VoxelWorld: ...

        def upload(
            self, items_of: dict[str, Sequence[MissionItem]] | None = None, *, strict: bool = True
        ) -> list[str]: ...

    def reroute(
        self, reason: str, *, deconflict: bool = True, in_air: bool = True
    ) -> RouteDeconfliction | None:
        """Route the unserved goals again among the usable vehicles (``in_air``: those on
        their routes too, paused first; else those on the ground) and fly them; the new
        routes as flown, or None (an Alert says why) when there is nothing to fly."""
        routes = self.route_service
        assert routes is not None
        open_ = routes.unserved()
        if not open_:
            return None
        paused = self._pause_for_reroute(reason) if in_air else []
        if paused is None:
            return None
        try:
            dec = self._reroute(reason, open_, paused, deconflict=deconflict)
        except BaseException:
            self._resume_paused(paused, "")
            raise
        if dec is None:
            self._resume_paused(paused, f"{reason}: ")
        return dec

    def _reroute(
        self, reason: str, open_: Sequence[str], paused: list[str], *, deconflict: bool
    ) -> RouteDeconfliction | None:
        routes, link = self.route_service, self.require_link()
        assert routes is not None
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
            usable = not (run.crashed or run.lost or run.held)
            if not usable or not (snap.on_ground or aid in paused):
                parked[aid] = snap.p_world_m
                continue
            starts[aid] = snap.p_world_m
            left_s[aid] = endurance_left_s(run, snap.battery_remaining_pct)
            t = routes.mission_time_s(aid, run.last_boot_s) if run.last_boot_s else None
            elapsed_s = max(elapsed_s, t or 0.0)
        if not starts:
            self.bus.emit(ev.Alert(message=f"{reason}: no usable vehicle to re-route"))
            return None
        airborne = [a for a in paused if not link.snapshot(self.runs[a].sysid).on_ground]
        rest = remaining_mission(self.mission, starts, open_, elapsed_s, left_s, airborne)
        if rest.too_late:
            late = ", ".join(rest.too_late)
            self.bus.emit(ev.Alert(message=f"{reason}: too late for {late} (latest_s passed)"))
        if not rest.mission.goals:
            return None
        mission = rest.mission
        if rest.airborne:  # they hover meanwhile: a shorter search
            limit_s = min(mission.planner.time_limit_s, IN_AIR_LIMIT_S)
            mission = dataclasses.replace(
                mission, planner=dataclasses.replace(mission.planner, time_limit_s=limit_s)
            )
        try:
            planned = plan_flown_routes(
                mission, self.world(), deconflict=deconflict, parked_m=parked,
                ends_m=rest.ends_m, airborne=rest.airborne,
            )  # fmt: skip
            plan, dec = planned.plan, planned.schedule
        except GcsError as exc:
            self.bus.emit(ev.Alert(message=f"{reason}: re-routing failed: {exc}"))
            return None
        if dec.unresolved and deconflict:
            pairs = ", ".join(f"{c.a}-{c.b}" for c in dec.unresolved[:4])
            self.bus.emit(ev.Alert(message=f"{reason}: the new routes conflict ({pairs})"))
            return None
        if dec.beyond_battery:  # its battery less the reserve, as the flight predicts
            self.bus.emit(ev.Alert(message=f"{reason}: the new routes would run "
                                   f"{', '.join(dec.beyond_battery)} out of battery"))  # fmt: skip
            return None
        new = {aid: route_mission(rl, mission) for aid, rl in dec.routes.items()}
        if not any(rm.stops for rm in new.values()):
            self.bus.emit(ev.Alert(message=f"{reason}: no vehicle can serve {', '.join(open_)}"))
            return None
        failed = self.upload({a: rm.mission.items for a, rm in new.items()}, strict=False)
        if failed:  # they hover where they paused: plan again around them, held
            for aid in failed:
                self.hold_for_good(aid, "did not take its new route: holding it")
            why = f"{reason}; upload to {', '.join(failed)} failed"
            left = [a for a in paused if a not in failed]
            again = self._reroute(why, open_, left, deconflict=deconflict)
            if again is None:  # their new routes are on board, unchecked: never resumed
                for aid in [a for a in new if a not in failed]:
                    self.hold_for_good(aid, "could not be re-routed again: holding it")
            return again
        now = time.monotonic()
        for aid, rm in new.items():
            self.runs[aid].take_mission(rm.end, None, rm.mission, now)
            routes.assign(aid, rm.stops, now)
        self._start_routes(list(new), rest.airborne)
        for aid in [a for a in airborne if a not in new]:  # no goal, no way home
            self.hold_for_good(aid, "has no goal left: holding it (landed at the end)")
        for aid in [a for a in paused if a not in new and a not in airborne]:  # armed on its pad
            self.bus.emit(ev.Info(message=f"{reason}: no goal left for {aid}: it stays on its pad"))
            self.runs[aid].stand_down()
            with contextlib.suppress(GcsError):
                link.disarm(self.runs[aid].sysid)
        self.reroutes.append(reason)
        self.last_reroute = (plan, dec, mission)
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

    def _start_routes(self, agents: list[str], airborne: frozenset[str]) -> None:
        """Start the uploaded routes together (a vehicle on the ground armed first); one that
        fails to start is held (the flight does not wait for it)."""
        link = self.require_link()
        for aid in [a for a in agents if a not in airborne]:
            try:
                self.arm_vehicle(link, aid)
            except GcsError:
                self.hold_for_good(aid, "did not arm for its new route: holding it")
        go = [a for a in agents if not self.runs[a].held]

        def start(aid: str) -> None:
            try:
                link.start_mission(self.runs[aid].sysid)
            except Exception:
                self.hold_for_good(aid, "did not start its new route: holding it")
                raise

        self.for_each(go, start, "reroute")
