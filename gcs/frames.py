"""The one place where frames are converted.

World frame (mission files, planner, plant): x east, y north, z up, metres, origin at the
mission's ``origin_lla``. MAVLink local frame: NED (north, east, down) with the same origin.
MAVLink global frame: WGS84 latitude/longitude in degrees and altitude AMSL in metres,
projected with PX4's azimuthal equidistant map projection (``MapProjection`` in PX4's
``lib/geo``) so that a position round-trips exactly as PX4 would compute it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

EARTH_RADIUS_M = 6371000.0
"""Mean Earth radius used by PX4's map projection (CONSTANTS_RADIUS_OF_EARTH), metres."""

FloatArray = NDArray[np.float64]


def world_to_ned(p_world_m: FloatArray) -> FloatArray:
    """World (east, north, up) to NED (north, east, down); works on (..., 3) arrays."""
    p = np.asarray(p_world_m, dtype=np.float64)
    return np.stack([p[..., 1], p[..., 0], -p[..., 2]], axis=-1)


def ned_to_world(p_ned_m: FloatArray) -> FloatArray:
    """NED (north, east, down) to world (east, north, up); works on (..., 3) arrays."""
    p = np.asarray(p_ned_m, dtype=np.float64)
    return np.stack([p[..., 1], p[..., 0], -p[..., 2]], axis=-1)


def world_yaw_to_ned_yaw(yaw_world_rad: float) -> float:
    """Yaw counter-clockwise from east (world) to yaw clockwise from north (NED)."""
    return math.remainder(math.pi / 2.0 - yaw_world_rad, 2.0 * math.pi)


def ned_yaw_to_world_yaw(yaw_ned_rad: float) -> float:
    """Yaw clockwise from north (NED) to yaw counter-clockwise from east (world)."""
    return math.remainder(math.pi / 2.0 - yaw_ned_rad, 2.0 * math.pi)


@dataclass(frozen=True)
class GeoOrigin:
    """Geodetic position of the world origin."""

    lat_deg: float
    """Latitude of the world origin, degrees north."""
    lon_deg: float
    """Longitude of the world origin, degrees east."""
    alt_m: float
    """Altitude of the world origin above mean sea level, metres."""

    def world_to_global(self, p_world_m: FloatArray) -> tuple[float, float, float]:
        """World point (east, north, up) to (lat_deg, lon_deg, alt_amsl_m)."""
        east_m, north_m, up_m = (float(v) for v in np.asarray(p_world_m, dtype=np.float64))
        lat_deg, lon_deg = self.ned_to_latlon(north_m, east_m)
        return lat_deg, lon_deg, self.alt_m + up_m

    def global_to_world(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> FloatArray:
        """(lat_deg, lon_deg, alt_amsl_m) to a world point (east, north, up)."""
        north_m, east_m = self.latlon_to_ned(lat_deg, lon_deg)
        return np.array([east_m, north_m, alt_amsl_m - self.alt_m], dtype=np.float64)

    def mavlink_alt_to_world_z(self, alt_m: float, relative: bool, home_z_m: float) -> float:
        """World z of a MAVLink altitude: above home (relative frames, home at world z
        ``home_z_m``) or above mean sea level (the other global frames)."""
        return home_z_m + alt_m if relative else alt_m - self.alt_m

    def ned_to_latlon(self, north_m: float, east_m: float) -> tuple[float, float]:
        """PX4 MapProjection::reproject: local north/east metres to lat/lon degrees."""
        lat0 = math.radians(self.lat_deg)
        lon0 = math.radians(self.lon_deg)
        x_rad = north_m / EARTH_RADIUS_M
        y_rad = east_m / EARTH_RADIUS_M
        c = math.hypot(x_rad, y_rad)
        if c < 1e-15:
            return self.lat_deg, self.lon_deg
        sin_c, cos_c = math.sin(c), math.cos(c)
        lat = math.asin(cos_c * math.sin(lat0) + x_rad * sin_c * math.cos(lat0) / c)
        lon = lon0 + math.atan2(
            y_rad * sin_c, c * math.cos(lat0) * cos_c - x_rad * math.sin(lat0) * sin_c
        )
        return math.degrees(lat), wrap_lon_deg(math.degrees(lon))

    def latlon_to_ned(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """PX4 MapProjection::project: lat/lon degrees to local north/east metres."""
        lat0 = math.radians(self.lat_deg)
        lon0 = math.radians(self.lon_deg)
        lat = math.radians(lat_deg)
        d_lon = math.radians(lon_deg) - lon0
        arg = math.sin(lat0) * math.sin(lat) + math.cos(lat0) * math.cos(lat) * math.cos(d_lon)
        c = math.acos(max(-1.0, min(1.0, arg)))
        k = c / math.sin(c) if abs(c) > 1e-15 else 1.0
        north = k * (
            math.cos(lat0) * math.sin(lat) - math.sin(lat0) * math.cos(lat) * math.cos(d_lon)
        )
        east = k * math.cos(lat) * math.sin(d_lon)
        return north * EARTH_RADIUS_M, east * EARTH_RADIUS_M


def wrap_lon_deg(lon_deg: float) -> float:
    """A longitude in [-180, 180): points east of the antimeridian wrap to the west."""
    return (lon_deg + 180.0) % 360.0 - 180.0


def degE7(value_deg: float) -> int:
    """Degrees to MAVLink's integer 1e-7 degrees."""
    return round(value_deg * 1e7)


def from_degE7(value: int) -> float:
    """MAVLink's integer 1e-7 degrees to degrees."""
    return value / 1e7


def world_attitude_to_ned(
    roll_rad: float, pitch_rad: float, yaw_world_rad: float
) -> tuple[float, float, float]:
    """Plant attitude (body x forward, y left, z up; positive pitch tilts thrust towards +x)
    to NED/FRD Euler angles (roll, pitch, yaw) as MAVLink's ATTITUDE reports them: the roll
    keeps its sign, the pitch flips (nose-down is negative in FRD), yaw goes through
    ``world_yaw_to_ned_yaw``."""
    return roll_rad, -pitch_rad, world_yaw_to_ned_yaw(yaw_world_rad)


def world_rates_to_ned(
    roll_rate_rps: float, pitch_rate_rps: float, yaw_rate_rps: float
) -> tuple[float, float, float]:
    """Body rates of the plant's FLU body frame to FRD body rates (p, q, r)."""
    return roll_rate_rps, -pitch_rate_rps, -yaw_rate_rps
