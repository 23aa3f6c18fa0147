"""The classic test of onboard avoidance on real sitl-sim processes (issue 13): eight vehicles
on a ring all fly to the antipodal place at once. With CA_ENABLE 1 they all get there within
twice the unconstrained time with no contact; without, the same swap ends in contacts."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import pytest
from mav_raw_client import RawClient
from test_sitl_avoidance import SEPARATION_M, Pilot

from sitl_sim import Fleet

pytestmark = pytest.mark.sitl  # starts simulator processes

RING_RADIUS_M = 6.0
VEHICLES = 8
CRUISE_MPS = 1.0
"""MPC_XY_CRUISE without a mission (FlightSpec's cruise_speed_mps)."""
ACCEL_MPS2 = 1.0
"""MPC_ACC_HOR's default."""
UNCONSTRAINED_S = 2 * RING_RADIUS_M / CRUISE_MPS + CRUISE_MPS / ACCEL_MPS2
"""A straight flight across the ring on the trapezoidal profile, s (simulated)."""
WALL_LIMIT_S = 150.0
"""Wall-clock cap of the swap (the limit that counts is simulated time)."""


def _ring() -> list[tuple[float, float, float]]:
    return [
        (
            RING_RADIUS_M * math.cos(2 * math.pi * i / VEHICLES),
            RING_RADIUS_M * math.sin(2 * math.pi * i / VEHICLES),
            0.0,
        )
        for i in range(VEHICLES)
    ]


def _ring_swap(tmp_path: Path, avoid: bool) -> tuple[float, int, float | None]:
    """(closest approach, vehicles crashed, simulated time until all arrived or None)."""
    logs = tmp_path / "logs"
    starts = _ring()
    extra = ["--workers", "2", "--param", f"CA_ENABLE={int(avoid)}"]
    arrived_after: float | None = None
    with Fleet(vehicles=VEHICLES, start_m=starts, speed=2, log_dir=logs, extra_args=extra) as fleet:
        client = RawClient()
        try:
            pilots = [Pilot(client, v) for v in fleet.vehicles]
            for p in pilots:
                p.take_off()
            for v in fleet.vehicles:
                v.wait_for(lambda s: s.in_air and s.position_world_m[2] > 0.8, 40, "take-off")
            alt = fleet.vehicles[0].fresh_truth().position_world_m[2]
            goals = [(-x, -y, alt) for x, y, _ in starts]
            t0 = fleet.vehicles[0].fresh_truth().t_s
            for p, g in zip(pilots, goals, strict=True):
                p.reposition(g)
            wall_limit = time.monotonic() + WALL_LIMIT_S
            while time.monotonic() < wall_limit:
                truths = [v.fresh_truth() for v in fleet.vehicles]
                if any(s.crashed for s in truths) and not avoid:
                    break
                if min(s.t_s for s in truths) - t0 > 2.0 * UNCONSTRAINED_S + 1.0:
                    break  # simulated time is up (a loaded machine runs slower than --speed)
                there = [
                    math.dist(s.position_world_m, g) < 0.3
                    for s, g in zip(truths, goals, strict=True)
                ]
                if all(there):
                    arrived_after = max(s.t_s for s in truths) - t0
                    break
                time.sleep(0.1)
            crashed = sum(v.fresh_truth().crashed for v in fleet.vehicles)
        finally:
            client.close()
    stats = [json.loads(p.read_text()) for p in sorted(logs.glob("worker-*.json"))]
    return min(float(s["closest_approach_m"]) for s in stats), crashed, arrived_after


def test_ring_of_eight_swaps_within_twice_the_unconstrained_time(tmp_path: Path) -> None:
    closest, crashed, arrived_after = _ring_swap(tmp_path, avoid=True)
    assert crashed == 0
    assert closest >= SEPARATION_M - 0.05, closest
    assert arrived_after is not None, "not every vehicle reached its goal"
    assert arrived_after <= 2.0 * UNCONSTRAINED_S, arrived_after


def test_ring_of_eight_without_avoidance_collides(tmp_path: Path) -> None:
    closest, crashed, _ = _ring_swap(tmp_path, avoid=False)
    assert crashed >= 2
    assert closest < 0.5, closest
