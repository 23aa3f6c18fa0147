"""Frame conversions: world ENU <-> NED <-> WGS84, as PX4's map projection computes them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.frames import (
    EARTH_RADIUS_M,
    GeoOrigin,
    degE7,
    from_degE7,
    ned_to_world,
    ned_yaw_to_world_yaw,
    world_to_ned,
    world_yaw_to_ned_yaw,
)

ORIGIN = GeoOrigin(65.6177, 22.1370, 10.0)


def test_world_to_ned_swaps_axes_and_flips_z() -> None:
    ned = world_to_ned(np.array([1.0, 2.0, 3.0]))  # east 1, north 2, up 3
    assert ned.tolist() == [2.0, 1.0, -3.0]
    assert ned_to_world(ned).tolist() == [1.0, 2.0, 3.0]


def test_world_to_ned_works_on_arrays() -> None:
    pts = np.arange(12.0).reshape(4, 3)
    assert np.array_equal(ned_to_world(world_to_ned(pts)), pts)


def test_yaw_conventions() -> None:
    assert world_yaw_to_ned_yaw(0.0) == pytest.approx(math.pi / 2)  # facing east
    assert world_yaw_to_ned_yaw(math.pi / 2) == pytest.approx(0.0)  # facing north
    for yaw in np.linspace(-3.0, 3.0, 13):
        assert ned_yaw_to_world_yaw(world_yaw_to_ned_yaw(yaw)) == pytest.approx(yaw)


def test_one_metre_north_is_one_metre_of_latitude_arc() -> None:
    lat, lon, alt = ORIGIN.world_to_global(np.array([0.0, 1.0, 2.5]))
    assert lon == pytest.approx(ORIGIN.lon_deg, abs=1e-12)
    assert math.radians(lat - ORIGIN.lat_deg) * EARTH_RADIUS_M == pytest.approx(1.0, rel=1e-9)
    assert alt == pytest.approx(12.5)


def test_east_offset_scales_with_cos_latitude() -> None:
    _, lon, _ = ORIGIN.world_to_global(np.array([10.0, 0.0, 0.0]))
    east_arc = math.radians(lon - ORIGIN.lon_deg) * EARTH_RADIUS_M * math.cos(math.radians(65.6177))
    assert east_arc == pytest.approx(10.0, rel=1e-6)


@pytest.mark.parametrize("p", [(0.0, 0.0, 0.0), (8.0, -7.0, 2.3), (-500.0, 1200.0, -3.0)])
def test_global_round_trip_is_exact_to_a_millimetre(p: tuple[float, float, float]) -> None:
    lat, lon, alt = ORIGIN.world_to_global(np.array(p))
    back = ORIGIN.global_to_world(lat, lon, alt)
    assert np.allclose(back, p, atol=1e-6)


def test_round_trip_through_mavlink_integers_stays_within_a_centimetre() -> None:
    p = np.array([6.5, -5.0, 1.0])
    lat, lon, alt = ORIGIN.world_to_global(p)
    back = ORIGIN.global_to_world(from_degE7(degE7(lat)), from_degE7(degE7(lon)), alt)
    assert np.allclose(back, p, atol=0.01)


def test_longitude_wraps_at_the_antimeridian() -> None:
    origin = GeoOrigin(0.0, 179.9999, 0.0)
    lat_deg, lon_deg, _ = origin.world_to_global(np.array([100.0, 0.0, 0.0]))
    assert -180.0 <= lon_deg < 180.0
    assert lon_deg == pytest.approx(-179.9992, abs=1e-4)
    assert lat_deg == pytest.approx(0.0, abs=1e-9)


def test_mavlink_altitudes_to_world_z() -> None:
    # AMSL: 12.5 m above sea level is 2.5 m above the origin at 10 m
    assert ORIGIN.mavlink_alt_to_world_z(12.5, relative=False, home_z_m=-1.0) == 2.5
    # relative frames: above home, whose world z is -1.0
    assert ORIGIN.mavlink_alt_to_world_z(2.0, relative=True, home_z_m=-1.0) == 1.0
