"""State references for the NMPC: a moving point along a polyline, or a hold at a point.

A ``PathReference`` moves along the waypoints (world ENU metres) with a trapezoidal speed
profile along arc length: it accelerates from rest at ``max_accel_mps2`` to
``cruise_speed_mps``, cruises, and decelerates to stop exactly at the last waypoint (a
triangular profile when the path is too short to reach cruise speed).

``horizon(t_s, n, dt_s)`` gives the (n, 8) state reference the NMPC wants: row j is the
state ``[p (3), v (3), roll 0, pitch 0]`` at time ``t_s + (j + 1) dt_s`` (see
``sitl_sim.nmpc.model`` for why the rows start one step ahead).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

from sitl_sim.dynamics.plant import NX
from sitl_sim.errors import ConfigError

FloatArray = npt.NDArray[np.float64]

DEFAULT_MAX_ACCEL_MPS2 = 1.0
"""Default acceleration and deceleration along the path, m/s^2."""
MIN_SEGMENT_M = 1e-9
"""Consecutive waypoints closer than this are merged, m."""


class Reference(Protocol):
    """Anything that gives the NMPC a state reference over its horizon."""

    def horizon(self, t_s: float, n: int, dt_s: float) -> FloatArray:
        """(n, 8) states at t_s + (j + 1) dt_s, j = 0..n-1."""
        ...


def horizon_times(t_s: float, n: int, dt_s: float) -> FloatArray:
    """Times t_s + (j + 1) dt_s for j = 0..n-1, s."""
    times: FloatArray = t_s + dt_s * np.arange(1, n + 1, dtype=np.float64)
    return times


@dataclass(frozen=True)
class TrapezoidProfile:
    """Arc length s(t) from 0 to length_m: accelerate, cruise, decelerate, stop."""

    length_m: float
    cruise_speed_mps: float
    max_accel_mps2: float

    @property
    def peak_speed_mps(self) -> float:
        """Cruise speed, or the triangular profile's peak on a short path, m/s."""
        return float(min(self.cruise_speed_mps, np.sqrt(self.max_accel_mps2 * self.length_m)))

    @property
    def accel_time_s(self) -> float:
        return self.peak_speed_mps / self.max_accel_mps2

    @property
    def cruise_time_s(self) -> float:
        v = self.peak_speed_mps
        if v <= 0.0:
            return 0.0
        return max(0.0, (self.length_m - v * self.accel_time_s) / v)

    @property
    def duration_s(self) -> float:
        return 2.0 * self.accel_time_s + self.cruise_time_s

    def arc_length_m(self, t_s: FloatArray) -> FloatArray:
        """s(t) for times since the start (clamped to [0, length_m])."""
        t = np.clip(np.asarray(t_s, dtype=np.float64), 0.0, self.duration_s)
        a, v, ta = self.max_accel_mps2, self.peak_speed_mps, self.accel_time_s
        t_dec = ta + self.cruise_time_s
        ramp_up = 0.5 * a * t * t
        cruise = 0.5 * a * ta * ta + v * (t - ta)
        ramp_down = self.length_m - 0.5 * a * (self.duration_s - t) ** 2
        s = np.where(t < ta, ramp_up, np.where(t < t_dec, cruise, ramp_down))
        result: FloatArray = np.clip(s, 0.0, self.length_m)
        return result

    def speed_mps(self, t_s: FloatArray) -> FloatArray:
        """ds/dt at the given times since the start (0 before and after)."""
        t = np.asarray(t_s, dtype=np.float64)
        a, v, ta = self.max_accel_mps2, self.peak_speed_mps, self.accel_time_s
        t_dec = ta + self.cruise_time_s
        up = a * t
        down = a * (self.duration_s - t)
        speed = np.where(t < ta, up, np.where(t < t_dec, v, down))
        outside = (t <= 0.0) | (t >= self.duration_s)
        result: FloatArray = np.where(outside, 0.0, np.clip(speed, 0.0, v))
        return result


class PathReference:
    """Moving reference along a polyline of waypoints (n, 3) in world metres."""

    def __init__(
        self,
        waypoints_m: FloatArray,
        cruise_speed_mps: float,
        max_accel_mps2: float = DEFAULT_MAX_ACCEL_MPS2,
        start_time_s: float = 0.0,
    ) -> None:
        self.waypoints_m = _clean_waypoints(waypoints_m)
        if not (np.isfinite(cruise_speed_mps) and cruise_speed_mps > 0.0):
            raise ConfigError(f"cruise speed must be > 0 m/s, got {cruise_speed_mps}")
        if not (np.isfinite(max_accel_mps2) and max_accel_mps2 > 0.0):
            raise ConfigError(f"max acceleration must be > 0 m/s^2, got {max_accel_mps2}")
        segments = np.diff(self.waypoints_m, axis=0)
        self._seg_len_m = np.linalg.norm(segments, axis=1)
        self._seg_dir = segments / np.maximum(self._seg_len_m, MIN_SEGMENT_M)[:, None]
        if segments.shape[0] == 0:  # a single waypoint: hold it
            self._seg_dir = np.zeros((1, 3))
        self._seg_start_m = np.concatenate([[0.0], np.cumsum(self._seg_len_m)])
        self.start_time_s = float(start_time_s)
        self.profile = TrapezoidProfile(self.length_m, float(cruise_speed_mps), max_accel_mps2)

    @property
    def length_m(self) -> float:
        """Arc length of the polyline, m."""
        return float(self._seg_start_m[-1])

    @property
    def end_time_s(self) -> float:
        """Time the reference stops at the last waypoint, s."""
        return self.start_time_s + self.profile.duration_s

    def position_at_arc_m(self, s_m: FloatArray) -> FloatArray:
        """Points (k, 3) at arc lengths s_m (k,)."""
        seg, along = self._locate(s_m)
        points: FloatArray = self.waypoints_m[seg] + along[:, None] * self._seg_dir[seg]
        return points

    def states_at(self, times_s: FloatArray) -> FloatArray:
        """Reference states (k, 8) at absolute times (k,)."""
        t = np.atleast_1d(np.asarray(times_s, dtype=np.float64)) - self.start_time_s
        s = self.profile.arc_length_m(t)
        seg, along = self._locate(s)
        states = np.zeros((t.size, NX))
        states[:, 0:3] = self.waypoints_m[seg] + along[:, None] * self._seg_dir[seg]
        states[:, 3:6] = self.profile.speed_mps(t)[:, None] * self._seg_dir[seg]
        return states

    def horizon(self, t_s: float, n: int, dt_s: float) -> FloatArray:
        """(n, 8) reference at t_s + (j + 1) dt_s."""
        return self.states_at(horizon_times(t_s, n, dt_s))

    def _locate(self, s_m: FloatArray) -> tuple[npt.NDArray[np.intp], FloatArray]:
        if self._seg_len_m.size == 0:
            zeros = np.zeros(np.size(s_m))
            return np.zeros(np.size(s_m), dtype=np.intp), zeros
        s = np.clip(np.atleast_1d(np.asarray(s_m, dtype=np.float64)), 0.0, self.length_m)
        seg = np.searchsorted(self._seg_start_m, s, side="right") - 1
        seg = np.clip(seg, 0, self._seg_len_m.size - 1)
        along: FloatArray = s - self._seg_start_m[seg]
        return seg, along


class HoldReference:
    """Hold still at a point (3,) in world metres."""

    def __init__(self, point_m: FloatArray) -> None:
        point = np.asarray(point_m, dtype=np.float64).reshape(3)
        if not np.isfinite(point).all():
            raise ConfigError(f"hold point must be finite, got {point}")
        self.point_m = point

    def horizon(self, t_s: float, n: int, dt_s: float) -> FloatArray:
        """(n, 8): the point, zero velocity, level attitude, at every row."""
        states = np.zeros((n, NX))
        states[:, 0:3] = self.point_m
        return states


def _clean_waypoints(waypoints_m: FloatArray) -> FloatArray:
    wp = np.asarray(waypoints_m, dtype=np.float64)
    if wp.ndim != 2 or wp.shape[1] != 3 or wp.shape[0] < 1:
        raise ConfigError(f"waypoints must have shape (n >= 1, 3), got {wp.shape}")
    if not np.isfinite(wp).all():
        raise ConfigError("waypoints must be finite")
    keep = np.concatenate([[True], np.linalg.norm(np.diff(wp, axis=0), axis=1) > MIN_SEGMENT_M])
    cleaned: FloatArray = wp[keep]
    return cleaned
