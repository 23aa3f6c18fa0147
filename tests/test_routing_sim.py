"""missions/inspection_4uav.toml (at 3 m/s) flown on a real sitl-sim (loopback UDP): each vehicle's
mission is its planned route (gcs.routing.route_legs, uploaded with gcs.link), every one of
the 40 points is visited and held for its service_s by the vehicle the plan chose (so
capabilities and payloads hold in flight too), and every vehicle lands."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from fly_support import wait_for

from gcs.core.mission_build import mission_from_legs
from gcs.link import Link, commands
from gcs.link.mission_upload import upload_all
from gcs.link.params import set_param_real32
from gcs.mission.spec import load_mission
from gcs.planning.world import VoxelWorld
from gcs.routing.mission_plan import plan_routes
from gcs.routing.route_legs import route_legs
from sitl_sim import Fleet

pytestmark = [pytest.mark.sitl, pytest.mark.slow]

ROOT = Path(__file__).resolve().parent.parent
INSPECTION = ROOT / "missions" / "inspection_4uav.toml"
SPEED = 10.0
PREFLIGHT_DISARM_S = 10.0
"""PX4's COM_DISARM_PRFLT default: a route that waits longer on its pad needs more."""
WALL_LIMIT_S = 900.0
"""Give up after this long (a loaded machine runs the simulator far below SPEED)."""
HOLD_TOL_S = 0.6
"""Held at least service_s minus this (the acceptance radius is entered before the hold)."""


def test_inspection_routes_fly_and_serve_every_point(tmp_path: Path) -> None:
    # at 3 m/s instead of the file's 1 m/s, with holds of 2 and 4 s instead of 5 and 10 s:
    # the same routes in less than half the simulated time
    fast = tmp_path / "inspection_fast.toml"
    text = INSPECTION.read_text()
    assert "cruise_speed_mps = 1.0" in text and "service_s = 10.0" in text
    text = text.replace("cruise_speed_mps = 1.0", "cruise_speed_mps = 3.0")
    fast.write_text(text.replace("service_s = 10.0", "service_s = 4.0").replace(
        "service_s = 5.0", "service_s = 2.0"))  # fmt: skip
    mission = load_mission(fast)
    world = VoxelWorld.from_spec(mission.world)
    plan = plan_routes(mission, world=world)
    assert not plan.solution.unserved
    geo = mission.world.geo_origin
    missions = {}
    served_by: dict[str, int] = {}
    for v, agent in enumerate(mission.agents):
        rl = route_legs(plan, mission, agent.id, land_z_m=agent.start_m[2])
        if rl is None:
            continue
        last_goal = plan.goals[plan.solution.routes[v].goals[-1]]
        missions[v + 1] = list(mission_from_legs(rl.legs, last_goal, geo).items)
        served_by.update({g: v + 1 for g in rl.goal_waypoints})
    assert sorted(served_by) == sorted(g.id for g in mission.goals)
    with Fleet(fast, speed=SPEED, log_dir=tmp_path) as fleet:
        link = Link([v.pymavlink_url for v in fleet.vehicles], geo)
        try:
            link.wait_for_vehicles(sorted(missions), 60.0)
            upload_all(link, missions)
            for sysid in missions:
                depart_s = plan.solution.routes[sysid - 1].depart_s
                if depart_s > 0.5 * PREFLIGHT_DISARM_S:
                    set_param_real32(link, sysid, "COM_DISARM_PRFLT", depart_s + PREFLIGHT_DISARM_S)
                commands.arm(link, sysid)
                commands.start_mission(link, sysid)
            tracks: dict[int, list[tuple[float, np.ndarray]]] = {s: [] for s in missions}
            flown: set[int] = set()
            deadline = time.monotonic() + WALL_LIMIT_S
            end_sim_s = plan.solution.makespan_s + 200.0
            while time.monotonic() < deadline and fleet.vehicle(1).truth().t_s < end_sim_s:
                for s in missions:
                    tr = fleet.vehicle(s).truth()
                    track = tracks[s]
                    if not track or tr.t_s > track[-1][0]:
                        track.append((tr.t_s, np.array(tr.position_world_m)))
                    assert not tr.crashed, f"vehicle {s} crashed: {tr.crash_reason}"
                    if tr.in_air:
                        flown.add(s)
                if flown == set(missions) and not any(
                    fleet.vehicle(s).truth().armed for s in missions
                ):
                    break
                time.sleep(0.02)
            state = {
                s: (
                    round(fleet.vehicle(s).truth().t_s, 1),
                    fleet.vehicle(s).truth().mode,
                    fleet.vehicle(s).truth().armed,
                    link.snapshot(s).mission_seq,
                    len(missions[s]),
                )
                for s in missions
            }
            wait_for(lambda: not any(fleet.vehicle(s).truth().armed for s in missions), 5.0,
                     f"every vehicle landed and disarmed: {state}")  # fmt: skip
        finally:
            link.close()
    radius = mission.flight.acceptance_radius_m + 0.15
    for goal in mission.goals:
        s = served_by[goal.id]
        t = np.array([a for a, _ in tracks[s]])
        p = np.array([b for _, b in tracks[s]])
        near = np.linalg.norm(p - np.array(goal.position_m), axis=1) <= radius
        assert near.any(), f"{goal.id} never reached by vehicle {s}"
        # the longest stay near the goal is its hold
        edges = np.flatnonzero(np.diff(np.concatenate([[0], near.astype(int), [0]])))
        stays = [t[min(b, len(t)) - 1] - t[a] for a, b in zip(edges[::2], edges[1::2], strict=True)]
        assert max(stays) >= goal.service_s - HOLD_TOL_S, f"{goal.id} held {max(stays):.1f} s"
