"""What the vehicles did while no ground station ran, recognised when ``gcs fly --resume``
reconnects: their MISSION_ITEM_REACHED messages went to nobody, but MISSION_CURRENT says it.

PX4 makes the next item current only once the vehicle reached the one before (within its
acceptance radius): a vehicle whose current item is past its goal's waypoint has reached
its goal, and one on the ground and disarmed with its last (landing) item current has
landed there too. A vehicle that the data-link-loss failsafe landed short of its goal is at
an earlier item, and is not counted.
"""

from __future__ import annotations

import math
import time

from gcs.core import events as ev
from gcs.core.fleet import FleetCore
from gcs.core.monitor import VehicleRun

SEQ_WAIT_S = 5.0
"""How long to wait for every vehicle's MISSION_CURRENT after the heartbeat (1 Hz), s."""


def recognise_unwatched_progress(core: FleetCore) -> list[str]:
    """Count the goals reached and the landings made while nobody watched (events and the
    fleet core's records, as if seen live); returns the agents whose goal was counted."""
    link = core.require_link()
    runs = {
        aid: r for aid, r in core.runs.items()
        if r.mission is not None and r.started_wall_s is not None
        and not (r.goal_reached and r.landed) and not (r.lost or r.crashed)
    }  # fmt: skip
    deadline = time.monotonic() + SEQ_WAIT_S
    while time.monotonic() < deadline and any(
        link.snapshot(r.sysid).mission_seq < 0 for r in runs.values()
    ):
        time.sleep(0.05)
    counted = []
    for aid, run in runs.items():
        snap, mission = link.snapshot(run.sysid), run.mission
        assert mission is not None
        if snap.mission_seq <= mission.goal_seq:
            continue
        landed = snap.mission_seq == mission.land_seq and snap.on_ground and not snap.armed
        if not run.goal_reached:
            where = snap.p_world_m  # past the goal: at it, or descending below it
            d = math.dist(where[:2], mission.goal_m[:2]) if where is not None else math.nan
            what = "landed and disarmed at" if landed else "flying"
            core.bus.emit(ev.Info(message=f"{aid}: {what} the last item of its mission, past "
                                  f"its goal {mission.goal}, while no ground station ran: the "
                                  "goal counts reached"))  # fmt: skip
            run.goal_reached = True
            if math.isfinite(d):
                run.goal_distance_m = min(run.goal_distance_m, d)
            core.reached_goals.add(mission.goal)
            core.bus.emit(ev.GoalReached(agent=aid, goal=mission.goal, distance_m=d))
            counted.append(aid)
        if landed and not run.landed:
            run.landed = True
            core.bus.emit(ev.Landed(agent=aid, sysid=run.sysid))
    _count_unwatched_stops(core, runs)
    core.changed()
    return counted


def _count_unwatched_stops(core: FleetCore, runs: dict[str, VehicleRun]) -> None:
    """A routes mission: the goals whose waypoints a vehicle left behind while nobody
    watched count served (the autopilot leaves a waypoint only once its hold is done)."""
    routes, link = core.route_service, core.require_link()
    if routes is None:
        return
    for aid, run in runs.items():
        snap = link.snapshot(run.sysid)
        track, _ = link.track_from(run.sysid, 0)
        if snap.mission_seq < 0 or not track:
            continue
        for goal in routes.passed_unwatched(aid, snap.mission_seq, track[-1].t_boot_s):
            core.bus.emit(ev.Info(message=f"{aid}: past the waypoint of {goal} while no ground "
                                  f"station ran: {goal} counts served"))  # fmt: skip


def resume_paused_routes(core: FleetCore) -> list[str]:
    """A routes run killed while its vehicles held for a re-routing in the air: the vehicles
    still holding (AUTO.LOITER, in the air, not held for good) with goals left on the route
    they hold on board (the run's: the missions were checked) fly on with it; the goals left
    unserved are re-routed from the ground at the end. Returns the agents resumed."""
    routes, link = core.route_service, core.require_link()
    if routes is None:
        return []
    paused = []
    for aid, run in core.runs.items():
        if run.held or run.lost or run.crashed or run.mission is None:
            continue
        snap = link.snapshot(run.sysid)
        left = [g for g in routes.route(aid) if g not in routes.served]
        if snap.mode == "AUTO.LOITER" and not snap.on_ground and left:
            paused.append(aid)
    if paused:
        core.bus.emit(ev.Info(message=f"{', '.join(paused)} held for a re-routing when the "
                              "ground station stopped: they fly on with their routes"))  # fmt: skip
        core.for_each(paused, lambda a: link.resume_mission(core.runs[a].sysid), "resume")
    return paused
