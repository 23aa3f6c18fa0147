"""``gcs export``: each vehicle's assigned mission as a QGroundControl .plan or WPL 110 file."""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path
from typing import Any


def add_parser(subparsers: Any) -> None:
    """Register ``gcs export``."""
    p = subparsers.add_parser(
        "export",
        help="write each vehicle's mission as a QGroundControl .plan or WPL 110 file",
        description=(
            "Plan and assign the mission, then write each assigned agent's mission (take-off, "
            "the simplified waypoints in the global frame, land at the goal) as "
            "<agent>.plan (QGroundControl JSON) or <agent>.waypoints (QGC WPL 110)."
        ),
    )
    p.add_argument("mission", type=Path, help="mission file (TOML)")
    p.add_argument("--format", choices=["plan", "waypoints"], default="plan", dest="fmt")
    p.add_argument("--out", type=Path, default=Path("."), help="output folder (default .)")
    p.add_argument("--allow-partial", action="store_true", help="export the reachable goals")


def run(args: argparse.Namespace) -> int:
    """Export; returns the exit code."""
    from gcs.core.mission_build import build_vehicle_mission
    from gcs.mission.interchange import write_mission_files
    from gcs.mission.spec import load_mission
    from gcs.planning.plan import plan_mission
    from gcs.run.disk_fault import DiskFullError, describe
    from gcs.run.safe_path import inside

    mission = load_mission(args.mission)
    plan = plan_mission(mission, full_matrix=False, allow_partial=args.allow_partial)
    geo, flight = mission.world.geo_origin, mission.flight
    agents = {a.id: a for a in mission.agents}
    goals = {g.id: g for g in mission.goals}
    for aid, path in plan.paths.items():
        start = agents[aid].start_m
        vm = build_vehicle_mission(path, start, goals[path.goal].position_m, flight, geo)
        home = geo.world_to_global(start)  # type: ignore[arg-type]
        inside(args.out, f"{aid}.{args.fmt}")  # OutsideFolderError: never written elsewhere
        try:
            (target,) = write_mission_files(
                args.out, aid, vm.items, home, flight.cruise_speed_mps, formats=(args.fmt,)
            )
        except OSError as exc:  # a full disk: exit 1 naming the file, not bad input
            half = args.out / f"{aid}.{args.fmt}"
            with contextlib.suppress(OSError):
                half.unlink()
            raise DiskFullError(describe(half, exc)) from None
        print(f"{aid} -> {path.goal}: {target}", file=sys.stdout)
    return 0
