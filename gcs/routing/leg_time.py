"""Flight times of route legs as sitl-sim flies them (the prediction's reference profile,
:mod:`gcs.planning.deconflict.profile`): what the solver adds to a leg's length over the
vehicle's speed, and the time of a flown leg from its waypoints.

Each waypoint is a trapezoid from rest to rest, so a leg of length d flown in one straight
segment takes at most ``d / v + v / a`` (plus the tracking lag); a take-off climbs, a landing
descends and waits for the land detector. The solver sees, for every leg, its length bound
(:data:`gcs.planning.costmodel.FREE_COST_PER_M`) over the speed plus that overhead; the legs
of the chosen routes are then timed segment by segment on their simplified waypoints.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from gcs.mission.spec import FlightSpec, Vec3
from gcs.planning.deconflict.predict import FlightLegs, go_to_s, predict
from gcs.planning.deconflict.profile import VehicleProfile


@dataclass(frozen=True)
class LegOverheads:
    """What a vehicle's legs take beyond their length over its cruise speed, s."""

    leg_s: float
    """Each leg: the accelerations from and to rest, and the tracking lag."""
    takeoff_s: float
    """The take-off's climb to its height."""
    landing_s: float
    """Over the landing point (the last waypoint is done within the acceptance radius of
    it), the descent from above the pad and the land detector's wait."""


def leg_overheads(flight: FlightSpec, speed_mps: float) -> LegOverheads:
    """The overheads of a vehicle flying at ``speed_mps`` under a mission's ``[flight]``."""
    prof = VehicleProfile.from_flight(flight)
    climb_m = max(prof.takeoff_alt_m, prof.min_takeoff_height_m)
    descent_m = prof.takeoff_alt_m + prof.land_below_ground_m
    return LegOverheads(
        leg_s=speed_mps / prof.accel_mps2 + prof.tracking_lag_s,
        takeoff_s=go_to_s(climb_m, prof.takeoff_speed_mps, prof.acceptance_radius_m, prof),
        landing_s=go_to_s(prof.acceptance_radius_m, speed_mps, prof.land_xy_radius_m, prof)
        + go_to_s(descent_m, prof.land_speed_mps, prof.land_below_ground_m, prof)
        + prof.land_detect_s,
    )


def flown_leg_s(points_m: Sequence[Vec3], speed_mps: float, flight: FlightSpec) -> float:
    """Flight time through ``points_m`` in order (the leg's start first) at ``speed_mps``,
    as the prediction flies it (each go-to from where the reference stood when the last one
    was done), s: no take-off, no landing."""
    if len(points_m) < 2:
        return 0.0
    legs = FlightLegs(
        agent="", start_m=points_m[0], waypoints_m=tuple(points_m[1:]), takeoff_z_m=None,
        land_z_m=None, lands=False, speed_mps=speed_mps,
    )  # fmt: skip
    # uncached: one-off legs would push the deconfliction's routes out of predict's cache
    trajectory = predict.__wrapped__(legs, VehicleProfile.from_flight(flight))
    return trajectory.waypoint_times_s[-1]
