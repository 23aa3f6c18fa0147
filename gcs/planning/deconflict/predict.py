"""Predicted trajectories: where each vehicle is at every time of its mission.

A vehicle's mission is described by :class:`FlightLegs` (start delay on the ground, take-off,
waypoints with hold times, an optional cruise speed, then a landing or a hover at the goal);
:func:`predict` turns it into a :class:`Trajectory` by following the reference profile of
:mod:`gcs.planning.deconflict.profile`, the way sitl-sim's AUTO.MISSION flies it: each leg is a
trapezoid from where the reference stands, done once the vehicle (the reference
``tracking_lag_s`` behind) is within the acceptance radius of the leg's end. Times are seconds
from the vehicle's mission start (MISSION_START).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from gcs.mission.spec import Vec3
from gcs.planning.deconflict.profile import VehicleProfile

FloatArray = NDArray[np.float64]

KNOT_DT_S = 0.1
"""Spacing of the knots that sample a leg's speed profile, s."""


@dataclass(frozen=True)
class FlightLegs:
    """What one vehicle flies, in world metres (the input of the prediction)."""

    agent: str
    start_m: Vec3
    """Where the vehicle is when its mission starts (on its pad, or in the air)."""
    waypoints_m: tuple[Vec3, ...]
    """Waypoints after the take-off; the last one is the goal."""
    takeoff_z_m: float | None
    """World z of the take-off (None: already in the air, no take-off)."""
    land_z_m: float | None
    """Ground z under the goal where it lands (None: it hovers at the goal)."""
    lands: bool = True
    """The mission ends with a landing (False: with a hover at the goal)."""
    start_delay_s: float = 0.0
    """Wait before anything else (on the ground before take-off), s."""
    holds_s: tuple[float, ...] = field(default_factory=tuple)
    """Hold time at each waypoint (empty: none), s."""
    speed_mps: float | None = None
    """Cruise speed of the waypoint legs (None: the profile's), m/s."""

    def hold_at(self, k: int) -> float:
        """Hold time at waypoint k, s."""
        return self.holds_s[k] if k < len(self.holds_s) else 0.0


@dataclass(frozen=True)
class Trajectory:
    """Predicted vehicle positions: linear between knots, constant before and after."""

    agent: str
    times_s: FloatArray
    """Knot times (k,), increasing, s from the mission start."""
    points_m: FloatArray
    """Knot positions (k, 3), world metres."""
    waypoint_times_s: tuple[float, ...]
    """When each waypoint is reached (the take-off point first when there is one), s."""
    end_s: float
    """When the vehicle comes to rest for good (landed, or holding at its goal), s."""
    start_s: float = 0.0
    """When it leaves its start (its start delay), s: it moves from then until ``end_s``."""

    def at(self, times_s: FloatArray) -> FloatArray:
        """Positions (n, 3) at the given times (n,)."""
        t = np.asarray(times_s, dtype=np.float64)
        out = np.empty((t.size, 3))
        for ax in range(3):
            out[:, ax] = np.interp(t, self.times_s, self.points_m[:, ax])
        return out


def _arc_time_s(s_m: float, length_m: float, speed_mps: float, accel_mps2: float) -> float:
    """Time at which a trapezoid from rest reaches arc length s_m, s."""
    peak = min(speed_mps, math.sqrt(accel_mps2 * length_m))
    ta = peak / accel_mps2
    sa = 0.5 * accel_mps2 * ta * ta
    cruise_s = max(0.0, (length_m - 2.0 * sa) / peak) if peak > 0 else 0.0
    duration = 2.0 * ta + cruise_s
    s = min(max(s_m, 0.0), length_m)
    if s <= sa:
        return math.sqrt(2.0 * s / accel_mps2)
    if s <= length_m - sa:
        return ta + (s - sa) / peak
    return duration - math.sqrt(max(0.0, 2.0 * (length_m - s) / accel_mps2))


def _arc_m(t_s: FloatArray, length_m: float, speed_mps: float, accel_mps2: float) -> FloatArray:
    """Arc length of the trapezoid from rest at times t_s since its start, m."""
    peak = min(speed_mps, math.sqrt(accel_mps2 * length_m))
    ta = peak / accel_mps2
    sa = 0.5 * accel_mps2 * ta * ta
    cruise_s = max(0.0, (length_m - 2.0 * sa) / peak) if peak > 0 else 0.0
    duration = 2.0 * ta + cruise_s
    t = np.clip(t_s, 0.0, duration)
    up = 0.5 * accel_mps2 * t * t
    mid = sa + peak * (t - ta)
    down = length_m - 0.5 * accel_mps2 * (duration - t) ** 2
    s = np.where(t < ta, up, np.where(t < ta + cruise_s, mid, down))
    result: FloatArray = np.clip(s, 0.0, length_m)
    return result


def go_to_s(length_m: float, speed_mps: float, radius_m: float, profile: VehicleProfile) -> float:
    """How long one go-to of the reference lasts: a trapezoid from rest over ``length_m``,
    done once the vehicle (``tracking_lag_s`` behind) is within ``radius_m`` of its end, s."""
    if length_m < 1e-6 or length_m <= radius_m:
        return 0.0
    arc_s = _arc_time_s(length_m - radius_m, length_m, speed_mps, profile.accel_mps2)
    return arc_s + profile.tracking_lag_s


class _Reference:
    """The reference point of the simulator's flight tasks, as knots in time."""

    def __init__(self, start_m: Vec3, t0_s: float, profile: VehicleProfile) -> None:
        self.p = np.asarray(start_m, dtype=np.float64)
        self.t = t0_s
        self.prof = profile
        self.times: list[float] = [t0_s]
        self.points: list[FloatArray] = [self.p.copy()]

    def leg(self, target_m: FloatArray, speed_mps: float, radius_m: float) -> None:
        """A go-to from the reference to target, done when the lagging vehicle is within
        radius_m of it (the next leg starts where the reference then stands)."""
        delta = target_m - self.p
        length = float(np.linalg.norm(delta))
        if length < 1e-6:
            return
        direction = delta / length
        a = self.prof.accel_mps2
        done = go_to_s(length, speed_mps, radius_m, self.prof)
        ts = np.append(np.arange(KNOT_DT_S, done, KNOT_DT_S), done)
        s = _arc_m(ts, length, speed_mps, a)
        pts = self.p + s[:, None] * direction
        self.times.extend((self.t + ts).tolist())
        self.points.extend(pts)
        self.t += done
        self.p = pts[-1].copy()

    def hold(self, point_m: FloatArray, duration_s: float) -> None:
        """Hold at a point (the reference jumps to it) for a while."""
        self.p = np.asarray(point_m, dtype=np.float64).copy()
        self.times.append(self.t + 1e-3)
        self.points.append(self.p.copy())
        if duration_s > 0:
            self.t += duration_s
            self.times.append(self.t)
            self.points.append(self.p.copy())


@functools.lru_cache(maxsize=4096)
def predict(legs: FlightLegs, profile: VehicleProfile) -> Trajectory:
    """The predicted trajectory of one vehicle's mission. A pure function of two frozen
    values, so it is cached (deconfliction predicts the same legs several times: before,
    in the ordering, in each resolution round, after); the arrays are read-only."""
    prof = profile
    start = np.asarray(legs.start_m, dtype=np.float64)
    ref = _Reference(legs.start_m, legs.start_delay_s, prof)
    reached: list[float] = []
    lag = prof.tracking_lag_s
    if legs.takeoff_z_m is not None:
        top = np.array([start[0], start[1], max(legs.takeoff_z_m, start[2])])
        top[2] = max(top[2], start[2] + prof.min_takeoff_height_m)
        ref.leg(top, prof.takeoff_speed_mps, prof.acceptance_radius_m)
        reached.append(ref.t)
    speed = legs.speed_mps or prof.cruise_speed_mps
    for k, wp in enumerate(legs.waypoints_m):
        ref.leg(np.asarray(wp, dtype=np.float64), speed, prof.acceptance_radius_m)
        reached.append(ref.t)
        if legs.hold_at(k) > 0:
            ref.hold(np.asarray(wp, dtype=np.float64), legs.hold_at(k))
    goal = np.asarray(legs.waypoints_m[-1] if legs.waypoints_m else legs.start_m)
    descent_from = 0
    if legs.land_z_m is None or not legs.lands:
        ref.hold(goal, 0.0)
        end = ref.t + lag
    else:
        ref.leg(np.array([goal[0], goal[1], ref.p[2]]), speed, prof.land_xy_radius_m)
        ground = legs.land_z_m
        bottom = np.array([ref.p[0], ref.p[1], ground - prof.land_below_ground_m])
        descent_from = len(ref.points)
        ref.leg(bottom, prof.land_speed_mps, prof.land_below_ground_m)  # done: touch-down
        end = ref.t + prof.land_detect_s
    times = np.asarray(ref.times) + lag
    points = np.asarray(ref.points)
    if legs.land_z_m is not None and legs.lands:
        # the descent stops on the ground (it aims below it); only the descent: a pad lower
        # than the goal's ground (a street next to a roof) is not lifted with it
        points[descent_from:, 2] = np.maximum(points[descent_from:, 2], legs.land_z_m)
    times = np.concatenate([[0.0], times, [max(end, times[-1]) + 1e-3]])
    points = np.vstack([start, points, points[-1]])
    order = np.maximum.accumulate(times)  # strictly non-decreasing knot times
    order.setflags(write=False)
    points.setflags(write=False)
    return Trajectory(
        legs.agent, order, points, tuple(reached), float(end), float(legs.start_delay_s)
    )
