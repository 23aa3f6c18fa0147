"""The legs a vehicle flies for a planned path: the one description that both the uploaded
mission (``gcs/core/mission_build.py``) and the prediction (:mod:`gcs.planning.deconflict.predict`)
are made from, so that what is predicted is what is flown."""

from __future__ import annotations

from gcs.mission.spec import FlightSpec, Vec3
from gcs.planning.deconflict.predict import FlightLegs
from gcs.planning.plan_types import PathPlan


def path_legs(
    path: PathPlan,
    start_m: Vec3,
    goal_m: Vec3,
    flight: FlightSpec,
    *,
    land_z_m: float | None = None,
    airborne: bool = False,
) -> FlightLegs:
    """Legs of one agent's path: start delay, take-off above the start (unless airborne),
    the simplified waypoints after the start voxel with the exact goal last, then a landing
    on ``land_z_m`` (the ground under the goal) or, with ``at_goal = "hover"``, a hover."""
    waypoints = (*path.waypoints_m[1:-1], goal_m)
    holds = tuple(path.holds_s[: len(waypoints)])
    return FlightLegs(
        agent=path.agent,
        start_m=start_m,
        waypoints_m=waypoints,
        takeoff_z_m=None if airborne else start_m[2] + flight.takeoff_alt_m,
        land_z_m=land_z_m,
        lands=flight.at_goal == "land",
        start_delay_s=path.start_delay_s,
        holds_s=holds,
        speed_mps=path.speed_mps,
    )
