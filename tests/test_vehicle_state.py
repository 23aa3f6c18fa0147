"""The link's per-vehicle state keeps a bounded track window with absolute indices."""

from __future__ import annotations

from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from gcs.frames import GeoOrigin, degE7
from gcs.link.vehicle_state import TRACK_WINDOW, VehicleState

GEO = GeoOrigin(lat_deg=65.6, lon_deg=22.1, alt_m=10.0)


def _position(k: int) -> Any:
    """A real GLOBAL_POSITION_INT (packed and parsed) k metres-ish north of the origin."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    lat, lon, alt = GEO.world_to_global(np.array([0.0, float(k), 5.0]))
    msg = mavlink.MAVLink_global_position_int_message(
        k * 100, degE7(lat), degE7(lon), int(alt * 1000), 5000, 0, 0, 0, 0
    )
    return mav.parse_char(msg.pack(mav))


def test_track_window_is_bounded_and_indices_stay_absolute() -> None:
    state = VehicleState(1, GEO)
    n = TRACK_WINDOW + 500
    for k in range(n):
        state.apply(_position(k), now_s=float(k))
    first, end = state.track_from(0)
    assert end == n
    assert len(first) == TRACK_WINDOW  # the oldest 500 samples are gone from memory
    assert abs(first[0].p_world_m[1] - 500.0) < 0.01
    assert abs(first[-1].p_world_m[1] - (n - 1)) < 0.01
    tail, end2 = state.track_from(n - 3)
    assert end2 == n and len(tail) == 3
    assert abs(tail[0].p_world_m[1] - (n - 3)) < 0.01
    none, end3 = state.track_from(end)
    assert none == [] and end3 == n
    latest = state.latest_sample()
    assert latest is not None and latest.t_boot_s == (n - 1) / 10.0


def test_a_reader_behind_the_window_resumes_at_its_start() -> None:
    state = VehicleState(1, GEO)
    got, index = state.track_from(0)
    assert got == [] and index == 0
    for k in range(10):
        state.apply(_position(k), now_s=float(k))
    got, index = state.track_from(index)
    assert len(got) == 10 and index == 10
    for k in range(10, 10 + TRACK_WINDOW + 5):
        state.apply(_position(k), now_s=float(k))
    got, index = state.track_from(index)
    assert len(got) == TRACK_WINDOW and index == TRACK_WINDOW + 15
    assert abs(got[0].p_world_m[1] - 15.0) < 0.01
