"""Writes report.json and report.png of a flight from the fleet core's records and the
tracks read back from the run's .tlogs; and the verdict of a flight whose disk filled."""

from __future__ import annotations

import contextlib
import math
from typing import Any

from gcs.core.fleet import FleetCore
from gcs.core.fleet_reroute import endurance_left_s
from gcs.core.outcome import FlightResult, Outcome
from gcs.report.flight import FlownTrack, build_report
from gcs.run.disk_fault import DiskFault, DiskFullError, describe
from gcs.run.folder import RunFolder


def flown_tracks(core: FleetCore, folder: RunFolder) -> dict[str, FlownTrack]:
    """Each vehicle's recorded track since its mission started (all of it if never started),
    read back from the run's .tlogs: they hold everything every ground-station process of
    the run received (the link keeps only a short window in memory)."""
    from gcs.link.tlog import read_track

    tracks: dict[str, FlownTrack] = {}
    for aid, run in core.runs.items():
        path = folder.path / f"{aid}_sys{run.sysid}.tlog"
        samples = read_track(path, core.mission.world.geo_origin)
        tracks[aid] = FlownTrack.of(aid, samples, run.started_wall_s)
    return tracks


def write_report(
    core: FleetCore, folder: RunFolder, result: FlightResult | bool, reason: str = ""
) -> dict[str, Any]:
    """Build the report, write report.json and report.png; returns the report object.

    ``result``: the core's typed outcome; a bool (with ``reason``) is the older form
    (goals served, reason) of :meth:`FleetCore.fly_until_done`: the outcome is then judged
    again from the core's records."""
    from gcs.report.plot import plot_report

    if not isinstance(result, FlightResult):
        result = core.outcome()
        result = FlightResult(result.outcome, reason or result.reason, result.losses)
    world = core.world()
    tracks = flown_tracks(core, folder)
    runs = list(core.runs.values())
    flight = core.mission.flight
    report = build_report(
        runs,
        tracks,
        world,
        success=result.outcome is Outcome.SUCCESS,
        reason=result.reason,
        acceptance_radius_m=flight.acceptance_radius_m,
        outcome=result.outcome.value,
        body_radius_m=flight.body_radius_m,
        separation_m=flight.separation_m,
    )
    report["losses"] = [
        {"agent": x.agent, "sysid": x.sysid, "what": x.what, "detail": x.detail}
        for x in result.losses
    ]
    report["separation"]["watch"] = core.separation.summary()
    report["run_dir"] = str(folder.path)
    report["reassignments"] = [r.to_json() for r in core.reassignments]
    report["reached_goals"] = sorted(core.reached_goals)
    link = core.link
    heard = set(link.sysids()) if link is not None else set()
    for entry in report["vehicles"]:
        run = core.runs[entry["agent"]]
        entry["earlier_goals"] = [goal for goal, _m in run.history]
        entry["returned"] = run.returned
        pct = link.snapshot(run.sysid).battery_remaining_pct if link and run.sysid in heard else -1
        entry["battery_remaining_pct"] = pct if pct >= 0 else None
    if core.route_service is not None:
        add_routes(report, core)
    folder.write_json("report.json", report)
    planned = {a: r.mission.route_m for a, r in core.runs.items() if r.mission is not None}
    earlier = {a: [m.route_m for _g, m in r.history] for a, r in core.runs.items() if r.history}
    dropped = {a for a, r in core.runs.items() if r.lost or r.crashed}
    moved = {
        a for r in core.reassignments for a, g in r.new_assignment.items()
        if r.old_assignment.get(a) != g
    }  # fmt: skip
    png = folder.file("report.png")
    try:
        plot_report(png, core.mission, world, tracks, planned,
                    earlier_m=earlier, dropped=dropped, reassigned=moved,
                    crashed={a for a, r in core.runs.items() if r.crashed},
                    closest=report["separation"])  # fmt: skip
    except OSError as exc:  # a full disk: no half-written picture is left
        folder.fault.record(png, exc)
        with contextlib.suppress(OSError):
            png.unlink()
        raise DiskFullError(describe(png, exc)) from None
    return report


def add_routes(report: dict[str, Any], core: FleetCore) -> None:
    """A routes mission's report: per goal who served it and when (``goals``; ``t_planned_s``:
    when the first plan's flight predicted it, for the vehicle it was planned for), per vehicle
    the goals its routes gave it (``route``), those it served and the flight time its
    battery had left (``endurance_left_s``)."""
    routes = core.route_service
    assert routes is not None
    predicted = core.route_schedule.served_s if core.route_schedule is not None else {}
    report["goals"] = {
        g.id: {
            "planned_for": routes.planned_for.get(g.id),
            "t_planned_s": predicted.get(g.id),
            "served_by": routes.served[g.id].agent if g.id in routes.served else None,
            "t_served_s": routes.served[g.id].t_served_s if g.id in routes.served else None,
        }
        for g in core.mission.goals
    }
    for entry in report["vehicles"]:
        run = core.runs[entry["agent"]]
        entry["route"] = list(routes.given(run.agent.id))
        entry["served"] = list(routes.served_by(run.agent.id))
        pct = entry.get("battery_remaining_pct")
        left = endurance_left_s(run, pct if pct is not None else -1)
        entry["endurance_left_s"] = left if math.isfinite(left) else None


def end_on_disk_fault(outcome: Any, fault: DiskFault) -> None:
    """A flight during which a file of its run could not be written (``fault``) failed for
    that reason, whatever else happened (a full disk also stops the simulator's logs): the
    outcome (a :class:`gcs.core.flight.FlightOutcome`) becomes FAILED with the disk's error."""
    error = fault.error
    if error is not None and not isinstance(outcome.error, DiskFullError):
        outcome.outcome, outcome.reason, outcome.error = Outcome.FAILED, str(error), error
