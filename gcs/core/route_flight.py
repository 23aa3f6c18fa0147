"""The stages of ``gcs fly`` that differ for a routes mission (``[planner] assignment =
"routes"``), used by :class:`gcs.core.flight.Flight`: plan the routes (progress shown, a
schedule with conflicts left refused), and fly them, re-routing the goals a lost vehicle left
at once, in the air, and what is still left once the others have landed
(:mod:`gcs.core.fleet_reroute`)."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from gcs.core import events as ev
from gcs.core.fleet import FleetCore
from gcs.core.outcome import FlightResult
from gcs.errors import PlanningError
from gcs.routing.mission_plan import RoutePlan
from gcs.routing.route_deconflict import RouteDeconfliction

if TYPE_CHECKING:
    from gcs.core.flight import FlyOptions
    from gcs.core.monitor import VehicleRun

ROUTING_PROGRESS_S = 1.0
"""Least time between two progress lines of the routing solver, s."""


def routes_time_s(timeout_s: float, predicted_end_s: float) -> float:
    """The time limit of flying routes, in mission time: the mission's ``timeout_s``, and at
    least twice the routes' predicted end (``predicted_end_s``) plus a minute."""
    return max(timeout_s, 2.0 * predicted_end_s + 60.0)


def plan_routes_stage(core: FleetCore, options: FlyOptions) -> tuple[RoutePlan, RouteDeconfliction]:
    """Plan and deconflict the routes (the core adopts them); PlanningError when their start
    delays cannot keep every pair apart (unless deconfliction is off)."""
    bus, limit_s, last = core.bus, core.mission.planner.time_limit_s, [0.0]

    def progress(cost_s: float) -> None:
        now = time.monotonic()
        if now - last[0] >= ROUTING_PROGRESS_S:
            last[0] = now
            line = f"routing (limit {limit_s:g} s): best objective {cost_s:.1f} s"
            bus.emit(ev.Info(message=line))

    plan = core.plan_routes(
        allow_partial=options.allow_partial, deconflict=options.deconflict, progress=progress
    )
    dec = core.route_schedule
    assert dec is not None
    if dec.unresolved and options.deconflict:
        pairs = ", ".join(f"{c.a}-{c.b} {c.distance_m:.2f} m" for c in dec.unresolved[:4])
        raise PlanningError(
            f"the routes' start delays cannot keep every pair "
            f"{core.mission.flight.separation_m:g} m apart ({pairs}); --no-deconflict "
            "flies the routes as planned"
        )
    for c in dec.changes:
        bus.emit(ev.Info(message=f"deconfliction: {c.describe()}"))
    if not options.deconflict:
        bus.emit(
            ev.Info(
                message="--no-deconflict: flying the routes without start delays "
                f"({len(dec.unresolved)} predicted conflicts, predicted minimum separation "
                f"{dec.predicted_min_separation_m:.2f} m)"
            )
        )
    if dec.beyond_battery:
        who = ", ".join(dec.beyond_battery)
        bus.emit(ev.Alert(message=f"predicted: the flight of {who} eats into the battery reserve"))
    if dec.late_goals:
        late = ", ".join(dec.late_goals)
        bus.emit(ev.Alert(message=f"predicted with the start delays, {late} miss latest_s"))
    return plan, dec


def fly_routes(core: FleetCore, options: FlyOptions, limit_s: float) -> FlightResult:
    """Monitor the routes; at a crash (unless re-assignment is off) the goals left are
    re-routed among the others in the air and flown, and the flight's time limit grows to
    the new routes' end; what is still left once every vehicle has finished is re-routed
    from the ground, at most once per vehicle. A vehicle lost to its link may still fly its
    route (no failsafe need stop it): its goals wait until the others have landed."""

    def on_loss(run: VehicleRun, why: str) -> None:
        if not run.crashed:
            core.bus.emit(ev.Info(message=f"{why}: its goals are re-routed once the others "
                                  "have landed (it may still fly its route)"))  # fmt: skip
            return
        dec = core.reroute(why, deconflict=options.deconflict, in_air=True)
        if dec is not None:
            wave_s = routes_time_s(0.0, dec.predicted_end_s) / max(options.speed, 1e-6)
            core.supervisor.extend_wait(time.monotonic() + wave_s)

    result = core.fly_until_done(
        limit_s, land_others_on_fault=False, reassign=False,
        on_loss=on_loss if options.reassign else None,
    )  # fmt: skip
    routes = core.route_service
    assert routes is not None
    for _ in core.mission.agents if options.reassign else ():
        if result.timed_out or not routes.unserved():
            break
        why = "; ".join(x.describe() for x in result.losses) or "goals left unserved"
        dec = core.reroute(why, deconflict=options.deconflict, in_air=False)
        if dec is None:
            break
        wave_s = routes_time_s(0.0, dec.predicted_end_s) / max(options.speed, 1e-6)
        result = core.fly_until_done(
            options.timeout_s or wave_s, land_others_on_fault=False, reassign=False
        )
    return result
