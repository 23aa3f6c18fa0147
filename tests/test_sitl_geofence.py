"""The geofence at the world bounds on real sitl-sim processes (issue 16, section 3): targets
outside are refused up front, a vehicle flown towards the fence holds at it.

Set ``SITL_GEOFENCE_OFF=1`` to fly the same tests with GF_ACTION 0 (none): every test here
must then fail (the check that the fence is what makes them pass)."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from test_sitl_protocol import ORIGIN, POSITION_MASK, Client

from sitl_sim import Fleet

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

MISSION_ACCEPTED, MISSION_ERROR = 0, 1
ACCEPTED, DENIED = 0, 2
HOLD_MODE = (4 << 16) | (3 << 24)
OFFBOARD_MODE = 6 << 16
VELOCITY_MASK = 0x0DC7
LO_M, HI_M = (-6.0, -6.0, 0.0), (6.0, 6.0, 4.0)
WORLD = f"""
name = "fenced"
[world]
bounds_min_m = [{LO_M[0]}, {LO_M[1]}, {LO_M[2]}]
bounds_max_m = [{HI_M[0]}, {HI_M[1]}, {HI_M[2]}]
resolution_m = 0.5
[[agents]]
id = "A1"
start_m = [0.0, 0.0, 0.0]
[[agents]]
id = "A2"
start_m = [-3.0, -3.0, 0.0]
[[agents]]
id = "A3"
start_m = [3.0, -3.0, 0.0]
[[agents]]
id = "A4"
start_m = [-3.0, 3.0, 0.0]
[[goals]]
id = "T4"
position_m = [2.0, -2.0, 1.0]
[[goals]]
id = "T1"
position_m = [2.0, 2.0, 1.0]
[[goals]]
id = "T2"
position_m = [-2.0, 2.0, 1.0]
[[goals]]
id = "T3"
position_m = [0.0, 2.0, 1.0]
"""


@pytest.fixture(scope="module")
def sim(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Fleet]:
    mission = Path(tmp_path_factory.mktemp("fence")) / "fenced.toml"
    mission.write_text(WORLD)
    off = ["--param", "GF_ACTION=0"] if os.environ.get("SITL_GEOFENCE_OFF") else []
    with Fleet(mission, speed=5, extra_args=off) as fleet:
        yield fleet


def _inside_world(p: tuple[float, float, float]) -> bool:
    return all(lo <= v <= hi for v, lo, hi in zip(p, LO_M, HI_M, strict=True))


def _take_off(c: Client, sim: Fleet, z_m: float) -> None:
    assert c.command(400, 1.0).result == ACCEPTED
    assert c.command(22, 0, 0, 0, math.nan, math.nan, math.nan, ORIGIN.alt_m + z_m).result == 0
    vehicle = sim.vehicle(c.sysid)
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline and vehicle.fresh_truth().position_world_m[2] < z_m - 0.2:
        pass
    assert vehicle.position_world_m[2] >= z_m - 0.2


def _truth_for(sim: Fleet, sysid: int, sim_s: float) -> list[tuple[float, float, float]]:
    """Ground-truth positions for ``sim_s`` simulated seconds (no fixed sleeps)."""
    vehicle = sim.vehicle(sysid)
    t0 = vehicle.fresh_truth().t_s
    out = []
    while True:
        state = vehicle.fresh_truth()
        out.append(state.position_world_m)
        if state.t_s - t0 >= sim_s:
            return out


def test_a_10_km_take_off_is_denied_and_an_in_world_one_accepted(sim: Fleet) -> None:
    c = Client(sim, 0)
    try:
        assert c.command(400, 1.0).result == ACCEPTED
        ack = c.command(22, 0, 0, 0, math.nan, math.nan, math.nan, ORIGIN.alt_m + 10_000.0)
        assert ack is not None and ack.result == DENIED
        text = c.recv("STATUSTEXT", 2.0, lambda m: "geofence" in m.text)
        assert text is not None and text.text.startswith("Takeoff denied")
        assert max(p[2] for p in _truth_for(sim, c.sysid, 3.0)) < 0.1  # still on the ground
        assert c.command(400, 0.0).result == ACCEPTED
        _take_off(c, sim, 1.5)  # a take-off inside the world is still flown
    finally:
        c.close()


def test_a_reposition_500_m_away_is_denied_and_not_flown(sim: Fleet) -> None:
    c = Client(sim, 1)  # A2 at (-3, -3, 0)
    try:
        _take_off(c, sim, 1.5)
        lat, lon, alt = ORIGIN.world_to_global((500.0, -3.0, 1.5))
        ack = c.command(192, -1, 0, 0, math.nan, lat, lon, alt)
        assert ack is not None and ack.result == DENIED
        positions = _truth_for(sim, c.sysid, 4.0)
        assert max(math.dist(p, (-3.0, -3.0, 1.5)) for p in positions) < 0.5  # held there
    finally:
        c.close()


def test_an_offboard_setpoint_500_m_away_is_not_flown(sim: Fleet) -> None:
    c = Client(sim, 3)  # A4 at (-3, 3, 0)
    try:
        _take_off(c, sim, 1.5)
        far_ned = (3.0, 500.0, -1.5)  # 500 m east

        def send_far() -> None:
            c.mav.set_position_target_local_ned_send(
                0, c.sysid, 1, 1, POSITION_MASK, *far_ned, 0, 0, 0, 0, 0, 0, 0, 0
            )

        send_far()  # the stream first, then OFFBOARD (PX4's order)
        refused = c.recv("STATUSTEXT", 2.0, lambda m: m.text.startswith("Setpoint refused"))
        assert refused is not None and "geofence" in refused.text
        send_far()
        assert c.command(176, 1, 6, 0).result == ACCEPTED
        positions = []
        vehicle = sim.vehicle(c.sysid)
        t0 = vehicle.fresh_truth().t_s
        while vehicle.fresh_truth().t_s - t0 < 8.0:
            send_far()
            positions.append(vehicle.position_world_m)
        assert all(_inside_world(p) for p in positions)
        assert max(math.dist(p, (-3.0, 3.0, 1.5)) for p in positions) < 0.5  # held there
        assert c.heartbeat().custom_mode == OFFBOARD_MODE  # the stream is alive, not flown
    finally:
        c.close()


def test_a_vehicle_flown_outward_holds_at_the_fence(sim: Fleet) -> None:
    c = Client(sim, 2)  # A3 at (3, -3, 0): 2.85 m from the fence's east face
    try:
        _take_off(c, sim, 1.5)
        vehicle = sim.vehicle(c.sysid)

        def send_velocity() -> None:
            c.mav.set_position_target_local_ned_send(
                0, c.sysid, 1, 1, VELOCITY_MASK, 0, 0, 0, 0.0, 1.5, 0.0, 0, 0, 0, 0, 0
            )

        send_velocity()
        c.conn.recv_match(blocking=True, timeout=0.05)
        send_velocity()
        assert c.command(176, 1, 6, 0).result == ACCEPTED
        positions, breached = [], None
        t0 = vehicle.fresh_truth().t_s
        while vehicle.fresh_truth().t_s - t0 < 12.0:
            send_velocity()
            positions.append(vehicle.position_world_m)
            msg = c.conn.recv_match(type="STATUSTEXT", blocking=False)
            if msg is not None and msg.text.startswith("Geofence breached"):
                breached = msg
        assert breached is not None
        assert all(_inside_world(p) for p in positions)
        assert positions[-1][0] > 5.0  # it flew out to the fence, then stopped
        assert c.heartbeat().custom_mode == HOLD_MODE
    finally:
        c.close()


def test_a_mission_with_an_item_outside_the_world_is_refused(sim: Fleet) -> None:
    c = Client(sim, 0)
    try:
        assert c.upload([(0.0, 0.0, 1.0), (2.0, 0.0, 1.0)]) == MISSION_ACCEPTED
        result = c.upload([(0.0, 0.0, 1.0), (2.0, 0.0, 1.0), (40.0, 0.0, 1.0)])
        assert result == MISSION_ERROR
        text = c.recv("STATUSTEXT", 2.0, lambda m: "Geofence violation" in m.text)
        assert text is not None
        assert len(c.download()) == 2  # the old mission stays
    finally:
        c.close()
