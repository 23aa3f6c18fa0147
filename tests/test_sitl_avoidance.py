"""Onboard collision avoidance on real sitl-sim processes (issue 13): two vehicles sent head-on
at each other across two worker processes pass with the distance kept (CA_ENABLE 1), and
touch without it (the test measures something)."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import pytest
from mav_raw_client import RawClient, from_system

from gcs.frames import degE7
from sitl_sim import Fleet
from sitl_sim.testing.fleet_vehicle import FleetVehicle

pytestmark = pytest.mark.sitl  # starts simulator processes

CMD_ARM, CMD_TAKEOFF, CMD_REPOSITION = 400, 22, 192
MAV_FRAME_GLOBAL = 0
NAN = math.nan
SEPARATION_M = 1.0
"""CA_DIST_M's default without a mission: FlightSpec's separation_m."""
STARTS = [(0.0, 0.0, 0.0), (8.0, 0.0, 0.0)]


class Pilot:
    """Commands to one vehicle's listen port from a raw client."""

    def __init__(self, client: RawClient, v: FleetVehicle) -> None:
        self.client, self.v = client, v

    def command(self, command: int, *params: float) -> None:
        result = self.client.command_ack(self.v.listen_port, self.v.sysid, command, *params)
        assert result == 0, f"vehicle {self.v.sysid}: command {command} answered {result}"

    def take_off(self) -> None:
        self.command(CMD_ARM, 1.0)
        self.command(CMD_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, NAN)

    def reposition(self, p_m: tuple[float, float, float]) -> None:
        lat, lon, alt = self.v.global_at(p_m)
        msg = self.client.mav.command_int_encode(
            self.v.sysid, 1, MAV_FRAME_GLOBAL, CMD_REPOSITION, 0, 0,
            -1, 1, 0, NAN, degE7(lat), degE7(lon), alt,
        )  # fmt: skip
        since = time.monotonic()
        self.client.send(self.v.listen_port, msg)
        ack = self.client.wait_for(
            lambda m: from_system(self.v.sysid, "COMMAND_ACK")(m) and m.command == CMD_REPOSITION,
            3.0,
            since,
        )
        assert ack is not None and ack.result == 0, ack


def _closest_m(logs: Path) -> float:
    stats = [json.loads(p.read_text()) for p in sorted(logs.glob("worker-*.json"))]
    assert len(stats) == 2
    return min(float(s["closest_approach_m"]) for s in stats)


def _swap(tmp_path: Path, avoid: bool) -> tuple[float, list[bool], bool, Any]:
    """Both vehicles take off, then each flies to the other's place at once."""
    logs = tmp_path / "logs"
    extra = ["--workers", "2", "--param", f"CA_ENABLE={int(avoid)}"]
    with Fleet(vehicles=2, start_m=STARTS, speed=4, log_dir=logs, extra_args=extra) as fleet:
        v1, v2 = fleet.vehicles
        client = RawClient()
        try:
            p1, p2 = Pilot(client, v1), Pilot(client, v2)
            p1.take_off()
            p2.take_off()
            for v in (v1, v2):
                v.wait_for(lambda s: s.in_air and s.position_world_m[2] > 0.8, 30, "take-off")
            alt = v1.fresh_truth().position_world_m[2]
            goals = [(8.0, 0.0, alt), (0.0, 0.0, alt)]
            p1.reposition(goals[0])
            p2.reposition(goals[1])
            trajectory = client.wait_for(
                lambda m: from_system(v1.sysid, "TRAJECTORY_REPRESENTATION_WAYPOINTS")(m), 5.0
            )
            here = v1.fresh_truth().position_ned_m
            deadline = time.monotonic() + 15.0
            while time.monotonic() < deadline:
                truths = [v1.fresh_truth(), v2.fresh_truth()]
                if any(s.crashed for s in truths):
                    break
                if all(
                    math.dist(s.position_world_m, g) < 0.3
                    for s, g in zip(truths, goals, strict=True)
                ):
                    break
                time.sleep(0.05)
            truths = [v1.fresh_truth(), v2.fresh_truth()]
            crashed = any(s.crashed for s in truths)
            reached = [
                math.dist(s.position_world_m, g) < 0.3 for s, g in zip(truths, goals, strict=True)
            ]
        finally:
            client.close()
    return _closest_m(logs), reached, crashed, (trajectory, here)


def test_head_on_pair_passes_with_the_distance_kept(tmp_path: Path) -> None:
    closest, reached, crashed, (trajectory, here) = _swap(tmp_path, avoid=True)
    assert not crashed
    assert reached == [True, True]
    assert closest >= SEPARATION_M - 0.05, closest
    # the ground station sees the predicted trajectory: 5 points of the next second, NED
    assert trajectory is not None and trajectory.valid_points == 5
    first = (trajectory.pos_x[0], trajectory.pos_y[0], trajectory.pos_z[0])
    assert math.dist(first, here) < 1.5
    assert all(math.isfinite(x) for x in trajectory.pos_x)


def test_head_on_pair_touches_without_avoidance(tmp_path: Path) -> None:
    closest, _, crashed, _ = _swap(tmp_path, avoid=False)
    assert crashed
    assert closest < 0.5, closest


def test_a_silent_vehicle_hovering_in_the_path_is_flown_around(tmp_path: Path) -> None:
    """v2 hovers half-way and loses its link (its radio goes silent too): v1, sent through
    v2's place, keeps it as its last known state grown with time and flies around it."""
    logs = tmp_path / "logs"
    extra = ["--workers", "2", "--param", "CA_ENABLE=1"]
    starts = [(0.0, 0.0, 0.0), (4.0, 0.2, 0.0)]
    with Fleet(
        vehicles=2,
        start_m=starts,
        speed=4,
        log_dir=logs,
        allow_failure_injection=True,
        extra_args=extra,
    ) as fleet:
        v1, v2 = fleet.vehicles
        client = RawClient()
        try:
            p1, p2 = Pilot(client, v1), Pilot(client, v2)
            p1.take_off()
            p2.take_off()
            for v in (v1, v2):
                v.wait_for(lambda s: s.in_air and s.position_world_m[2] > 0.8, 30, "take-off")
            fleet.inject(v2.sysid, "link_lost")
            alt = v1.fresh_truth().position_world_m[2]
            goal = (8.0, 0.0, alt)
            p1.reposition(goal)
            there = v1.wait_for(lambda s: math.dist(s.position_world_m, goal) < 0.3, 40, "goal")
            assert not there.crashed and not v2.fresh_truth().crashed
        finally:
            client.close()
    assert _closest_m(logs) >= SEPARATION_M - 0.05
