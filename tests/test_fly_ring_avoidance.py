"""The ring swap flown by ``gcs fly`` with the ground station's deconfliction off
(``--no-deconflict``): missions/ring_8uav.toml (eight vehicles, each to the antipodal place,
pinned by ``assigned_to``) in a wider world, with ``[sim] avoidance = true``. The vehicles'
onboard avoidance (CA_ENABLE, turned on by the mission) takes them round each other; the ground
station only watches (no holds). Every vehicle reaches its goal, none touches another, and the
least distance between two centres stays near ``separation_m``, within twice the straight
flight's time. Without avoidance the same swap ends in contacts
(tests/test_sitl_avoidance_ring.py flies it piloted directly, both ways)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from fly_support import ROOT, assert_no_traceback, gcs

pytestmark = [pytest.mark.sitl, pytest.mark.slow]

RING = ROOT / "missions" / "ring_8uav.toml"
WALL_LIMIT_S = 400.0
UNCONSTRAINED_S = 12.0 + 1.0 + 2.0
"""Straight across the 6 m ring at 1 m/s (12 s), speeding up (1 s), the take-off (2 s)."""


def _ring_mission(tmp_path: Path, avoid: bool) -> Path:
    text = RING.read_text()
    assert "bounds_min_m = [-9.0, -9.0, 0.0]" in text and "[sim]" not in text
    text = text.replace("[-9.0, -9.0, 0.0]", "[-12.0, -12.0, 0.0]")
    text = text.replace("[9.0, 9.0, 4.0]", "[12.0, 12.0, 4.0]")  # room to go round
    path = tmp_path / "ring.toml"
    path.write_text(text + f"\n[sim]\navoidance = {str(avoid).lower()}\n")
    return path


def _fly(tmp_path: Path, avoid: bool) -> tuple[int, dict[str, Any]]:
    mission = _ring_mission(tmp_path, avoid)
    proc = gcs("fly", str(mission), "--no-deconflict", "--speed", "2", "--out",
               str(tmp_path / "run"), "--json", "--timeout", str(WALL_LIMIT_S),
               timeout_s=WALL_LIMIT_S + 120.0)  # fmt: skip
    assert_no_traceback(proc)
    return proc.returncode, json.loads(proc.stdout)


def test_the_ring_swap_flies_round_with_onboard_avoidance(tmp_path: Path) -> None:
    code, report = _fly(tmp_path, avoid=True)
    assert code == 0, report["reason"]
    vehicles = report["vehicles"]
    assert all(v["goal_reached"] and not v["crashed"] for v in vehicles), vehicles
    sep = report["separation"]
    assert sep["min_centre_distance_m"] >= 1.0 - 0.15, sep
    assert sep["watch"]["holds"] == 0  # the ground station only watched
    flight_s = max(v["flight_time_s"] for v in vehicles)
    assert flight_s <= 2 * UNCONSTRAINED_S, flight_s
