"""Writes report.json and report.png of a flight from the fleet core's records."""

from __future__ import annotations

from typing import Any

from gcs.core.fleet import FleetCore
from gcs.report import FlownTrack, build_report
from gcs.run_folder import RunFolder
from gcs.world import VoxelWorld


def flown_tracks(core: FleetCore) -> dict[str, FlownTrack]:
    """Each vehicle's recorded track since its mission started (all of it if never started)."""
    tracks: dict[str, FlownTrack] = {}
    for aid, run in core.runs.items():
        samples = []
        if core.link is not None and run.sysid in core.link.sysids():
            samples = core.link.vehicle(run.sysid).track_since(0)
        tracks[aid] = FlownTrack.of(aid, samples, run.started_wall_s)
    return tracks


def write_report(core: FleetCore, folder: RunFolder, success: bool, reason: str) -> dict[str, Any]:
    """Build the report, write report.json and report.png; returns the report object."""
    from gcs.report_plot import plot_report

    world = VoxelWorld.from_spec(core.mission.world)
    tracks = flown_tracks(core)
    runs = list(core.runs.values())
    report = build_report(
        runs,
        tracks,
        world,
        success=success,
        reason=reason,
        acceptance_radius_m=core.mission.flight.acceptance_radius_m,
    )
    report["run_dir"] = str(folder.path)
    folder.write_json("report.json", report)
    planned = {a: r.mission.route_m for a, r in core.runs.items() if r.mission is not None}
    plot_report(folder.path / "report.png", core.mission, world, tracks, planned)
    return report
