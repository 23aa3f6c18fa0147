"""The honest simulator on real sitl-sim processes: landing on a roof is a landing, two
vehicles that touch both crash (also across worker processes), and wind, gusts and position
noise act as asked (issue 11)."""

from __future__ import annotations

import json
import math
import statistics
import time
from pathlib import Path
from typing import Any

import pytest
from mav_raw_client import RawClient, from_system

from gcs.frames import degE7, world_to_ned
from sitl_sim import Fleet
from sitl_sim.process.truth import VehicleTruth
from sitl_sim.testing.fleet_vehicle import FleetVehicle

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

CMD_ARM, CMD_TAKEOFF, CMD_LAND, CMD_REPOSITION = 400, 22, 21, 192
MAV_STATE_EMERGENCY = 6
MAV_FRAME_GLOBAL = 0
NAN = math.nan

ROOF_MISSION = """
name = "roof"
[world]
bounds_min_m = [-2.0, -2.0, 0.0]
bounds_max_m = [10.0, 6.0, 6.0]
resolution_m = 0.5
[[world.obstacles]]
kind = "box"
min_m = [4.0, -2.0, 0.0]
max_m = [8.0, 4.0, 3.0]
[[agents]]
id = "A1"
start_m = [0.0, 0.0, 0.0]
[[goals]]
id = "T1"
position_m = [6.0, 1.0, 4.5]
"""
ROOF_TOP_M = 3.0

HOVER_MISSION = """
name = "windy"
[world]
bounds_min_m = [-4.0, -4.0, 0.0]
bounds_max_m = [8.0, 4.0, 6.0]
resolution_m = 0.5
[[agents]]
id = "A1"
start_m = [0.0, 0.0, 0.0]
[[agents]]
id = "A2"
start_m = [4.0, 0.0, 0.0]
[[goals]]
id = "T1"
position_m = [0.0, 0.0, 2.0]
[[goals]]
id = "T2"
position_m = [4.0, 0.0, 2.0]
[sim]
wind_mps = [2.0, 1.0, 0.0]
gust_mps = 0.5
gps_noise_m = 0.4
seed = 7
"""
GPS_SIGMA_M = 0.4


class Pilot:
    """Commands to one vehicle's listen port from a raw client (it streams back to us)."""

    def __init__(self, client: RawClient, v: FleetVehicle) -> None:
        self.client, self.v = client, v

    def command(self, command: int, *params: float) -> None:
        result = self.client.command_ack(self.v.listen_port, self.v.sysid, command, *params)
        assert result == 0, f"vehicle {self.v.sysid}: command {command} answered {result}"

    def take_off(self) -> None:
        self.command(CMD_ARM, 1.0)
        self.command(CMD_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, NAN)
        self.v.wait_for(lambda s: s.in_air and s.position_world_m[2] > 0.8, 30, "take-off")

    def reposition(self, p_m: tuple[float, float, float]) -> None:
        """MAV_CMD_DO_REPOSITION as COMMAND_INT (degE7: float32 degrees are 0.4 m coarse)."""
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

    def go_to(self, p_m: tuple[float, float, float], tolerance_m: float = 0.2) -> None:
        self.reposition(p_m)
        self.v.wait_for(lambda s: math.dist(s.position_world_m, p_m) < tolerance_m, 40, str(p_m))


def _log(path: Path) -> list[dict[str, Any]]:
    return [json.loads(x) for x in path.read_text().splitlines()]


# -- (a) a roof is ground ---------------------------------------------------------------
def test_landing_on_a_roof_is_a_landing(tmp_path: Path) -> None:
    mission = tmp_path / "roof.toml"
    mission.write_text(ROOF_MISSION)
    with Fleet(mission, speed=8, log_dir=tmp_path / "logs") as fleet:
        v = fleet.vehicles[0]
        client = RawClient()
        try:
            pilot = Pilot(client, v)
            pilot.take_off()
            pilot.go_to((0.0, 1.0, 4.5))
            pilot.go_to((6.0, 1.0, 4.5))
            pilot.command(CMD_LAND)
            landed = v.wait_for(lambda s: not s.in_air or s.crashed, 40, "the touch-down")
            assert not landed.crashed, landed.crash_reason
            assert abs(landed.position_world_m[2] - ROOF_TOP_M) < 0.05
            rest = v.wait_for(lambda s: not s.armed, 20, "the auto-disarm on the roof")
            assert not rest.crashed and abs(rest.position_world_m[2] - ROOF_TOP_M) < 0.05
            texts = [m.text for _, m in client.messages() if m.get_type() == "STATUSTEXT"]
            assert "Landing detected" in texts and not any(t.startswith("Crash") for t in texts)
        finally:
            client.close()
    assert not any(x["event"] == "crash" for x in _log(v.log_path))


# -- (b) vehicle-vehicle contact ----------------------------------------------------------
def test_two_vehicles_flown_into_each_other_both_crash_across_workers(tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    starts = [(0.0, 0.0, 0.0), (4.0, 0.0, 0.0)]
    with Fleet(
        vehicles=2, start_m=starts, speed=8, log_dir=logs, extra_args=["--workers", "2"]
    ) as fleet:
        v1, v2 = fleet.vehicles
        assert len(fleet.process_ids()) >= 3  # the supervisor and two workers
        client = RawClient()
        try:
            p1, p2 = Pilot(client, v1), Pilot(client, v2)
            p1.take_off()
            p2.take_off()
            p1.reposition(v2.fresh_truth().position_world_m)  # v1 flies to where v2 hovers
            wreck1 = v1.wait_for(lambda s: s.crashed, 30, "the collision")
            wreck2 = v2.wait_for(lambda s: s.crashed, 5, "the other vehicle's crash")
            assert wreck1.crash_reason == "collision with vehicle 1 (sysid 2)"
            assert wreck2.crash_reason == "collision with vehicle 0 (sysid 1)"
            assert (wreck1.collided_with_sysid, wreck2.collided_with_sysid) == (2, 1)
            assert (v1.crash_reason, v2.collided_with_sysid) == (wreck1.crash_reason, 1)
            for v in (v1, v2):  # both fall to the floor
                down = v.wait_for(lambda s: s.position_world_m[2] < 0.05, 20, "the fall")
                assert down.crashed and not down.armed
                emergency = client.wait_for(
                    lambda m, v=v: (
                        from_system(v.sysid, "HEARTBEAT")(m)
                        and m.system_status == MAV_STATE_EMERGENCY
                    ),
                    5.0,
                )
                assert emergency is not None
                text = client.wait_for(
                    lambda m, v=v: (
                        from_system(v.sysid, "STATUSTEXT")(m) and m.text.startswith("Crash")
                    ),
                    1.0,
                )
                assert text is not None and "collision with vehicle" in text.text
        finally:
            client.close()
    crash1 = [x for x in _log(v1.log_path) if x["event"] == "crash"]
    crash2 = [x for x in _log(v2.log_path) if x["event"] == "crash"]
    assert [(c["what"], c["other_sysid"]) for c in crash1] == [
        ("collision with vehicle 1 (sysid 2)", 2)
    ]
    assert [(c["what"], c["other_sysid"]) for c in crash2] == [
        ("collision with vehicle 0 (sysid 1)", 1)
    ]


# -- (c) wind, gusts and position noise ----------------------------------------------------
def _hover_and_record(
    mission: Path, extra: list[str], tmp_path: Path, sim_s: float
) -> tuple[list[list[VehicleTruth]], list[list[tuple[float, tuple[float, float, float]]]]]:
    """Both vehicles take off and hold for ``sim_s`` simulated seconds: per vehicle the truth
    states and the reported LOCAL_POSITION_NED (t_s, north, east, down)."""
    with Fleet(mission, speed=5, log_dir=tmp_path, extra_args=extra) as fleet:
        client = RawClient()
        try:
            for v in fleet.vehicles:
                Pilot(client, v).take_off()
            for v in fleet.vehicles:  # settle at the hold point
                v.wait_for(lambda s: abs(s.velocity_world_mps[2]) < 0.05, 20, "the hold")
            truths: list[list[VehicleTruth]] = [[] for _ in fleet.vehicles]
            t0_s = fleet.vehicles[0].fresh_truth().t_s
            since = time.monotonic()
            while truths[0] == [] or truths[0][-1].t_s < t0_s + sim_s:
                for i, v in enumerate(fleet.vehicles):
                    s = v.fresh_truth()
                    if not truths[i] or s.t_s > truths[i][-1].t_s:
                        truths[i].append(s)
            reports: list[list[tuple[float, tuple[float, float, float]]]] = []
            for v in fleet.vehicles:
                msgs = [
                    m
                    for _, m in client.messages(since)
                    if from_system(v.sysid, "LOCAL_POSITION_NED")(m)
                ]
                reports.append([(m.time_boot_ms / 1e3, (m.x, m.y, m.z)) for m in msgs])
        finally:
            client.close()
    return truths, reports


def _errors_m(truths: list[VehicleTruth], reports: list[Any]) -> list[tuple[float, ...]]:
    """Reported minus true position (NED, m) at each report inside the truth samples, the
    truth interpolated linearly in simulated time."""
    out = []
    for t_s, ned in reports:
        after = next((k for k, s in enumerate(truths) if s.t_s >= t_s), None)
        if after is None or after == 0:
            continue
        a, b = truths[after - 1], truths[after]
        w = (t_s - a.t_s) / (b.t_s - a.t_s)
        p = [
            pa + w * (pb - pa)
            for pa, pb in zip(a.position_world_m, b.position_world_m, strict=True)
        ]
        true_ned = world_to_ned(p)
        out.append(tuple(float(r - q) for r, q in zip(ned, true_ned, strict=True)))
    return out


def test_hover_in_wind_holds_and_reports_a_noisy_position(tmp_path: Path) -> None:
    mission = tmp_path / "windy.toml"
    mission.write_text(HOVER_MISSION)  # the [sim] table: wind, gusts, noise, seed
    truths, reports = _hover_and_record(mission, [], tmp_path / "on", 40.0)
    for i, states in enumerate(truths):
        hold = states[0].position_world_m
        worst = max(math.dist(s.position_world_m, hold) for s in states)
        drift = max(math.dist(s.position_world_m[0:2], (4.0 * i, 0.0)) for s in states)
        assert worst < 0.6 and drift < 0.6, (i, worst, drift)  # the NMPC holds against it
    errors = [e for tr, rp in zip(truths, reports, strict=True) for e in _errors_m(tr, rp)]
    assert len(errors) > 200
    for axis in range(3):
        sigma = statistics.pstdev(e[axis] for e in errors)
        assert 0.6 * GPS_SIGMA_M < sigma < 1.4 * GPS_SIGMA_M, (axis, sigma)
    # flags override the file: everything off, the reported position is the true one
    off = ["--wind-mps", "0,0,0", "--gust-mps", "0", "--gps-noise-m", "0"]
    truths, reports = _hover_and_record(mission, off, tmp_path / "off", 10.0)
    errors = [e for tr, rp in zip(truths, reports, strict=True) for e in _errors_m(tr, rp)]
    assert len(errors) > 50
    assert max(abs(c) for e in errors for c in e) < 0.01
