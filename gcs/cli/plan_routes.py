"""``gcs plan`` of a routes mission (``[planner] assignment = "routes"``): costs between all
points, each vehicle's route with its times, legs; ``--json`` prints the whole route plan.

The solver's progress (time searched, best objective so far) goes to stderr while it searches,
at most twice a second, so a long ``time_limit_s`` shows that it is working; with ``--json``
stdout stays one line.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from rich.console import Console

from gcs.core.route_missions import planned_route_legs
from gcs.errors import MissionError
from gcs.mission.spec import Mission
from gcs.planning.costmodel import cell_costs
from gcs.planning.world import VoxelWorld
from gcs.report.route_text import print_routes
from gcs.routing.mission_plan import plan_routes
from gcs.routing.route_deconflict import deconflict_routes

PROGRESS_EVERY_S = 0.5
"""Least time between two progress lines."""


def run_routes(args: argparse.Namespace, mission: Mission, load_s: float) -> int:
    """Plan the routes, export what was asked, print tables or JSON."""
    if args.full is not None:
        raise MissionError(
            str(mission.path),
            "planner.assignment",
            "--full-matrix and --lazy are for one-to-one missions (routes search all points)",
        )
    err = Console(stderr=True)
    limit_s = mission.planner.time_limit_s
    last = [0.0, 0.0]  # time of the last line, start of the search

    def progress(cost_s: float) -> None:
        now = time.perf_counter()
        last[1] = last[1] or now
        if now - last[0] >= PROGRESS_EVERY_S:
            last[0] = now
            err.print(
                f"[dim]routing: {now - last[1]:.1f} of {limit_s:g} s, best objective "
                f"{cost_s:.1f} s[/dim]"
            )

    world = VoxelWorld.from_spec(mission.world)
    plan = plan_routes(mission, world=world, progress=progress)
    plan.timings_s["load"] = load_s
    if args.export_grid is not None:
        world.save_npz(args.export_grid, cell_costs(world.occupancy, mission.planner))
    if args.export_octomap is not None:
        from gcs.planning.octomap_io import write_bt_grid

        write_bt_grid(args.export_octomap, world.occupancy, world.origin_m, world.resolution_m)
    legs = planned_route_legs(plan, mission, world)
    schedule = deconflict_routes(legs, mission)
    if args.json:
        print(json.dumps({**plan.to_json(), "deconfliction": schedule.to_json()}))
    else:
        print_routes(plan, Console(width=None if sys.stdout.isatty() else 120), schedule)
    return 0
