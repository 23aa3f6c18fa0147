"""missions/inspection_4uav.toml (at 3 m/s, shorter holds) flown by ``gcs fly`` on its own
sitl-sim (loopback UDP): each vehicle's mission is its planned route, every one of the 40
points is served by the vehicle the plan chose (so capabilities and payloads hold in flight
too), each within its time window, each held for its service_s (read back from the vehicles'
recorded positions in the run's .tlogs), served when the plan's prediction says (never
earlier, at most 10 % later), and every vehicle lands: exit 0."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from fly_support import ROOT, assert_no_traceback, gcs

from gcs.link.tlog import read_track
from gcs.mission.spec import load_mission

pytestmark = [pytest.mark.sitl, pytest.mark.slow]

INSPECTION = ROOT / "missions" / "inspection_4uav.toml"
SPEED = 20.0
"""Asked of the simulator; it runs as fast as it can below that (about 7x with 4 vehicles on
2 cores), every check is in simulated time."""
WALL_LIMIT_S = 600.0
"""Wall-clock limit of the flight (gcs fly --timeout)."""
HOLD_TOL_S = 0.6
"""Held at least service_s minus this (the acceptance radius is entered before the hold)."""
EARLY_TOL_S = 1.0
"""A goal is served no earlier than its predicted time (report.json ``t_planned_s``) minus this:
the prediction is the reference the vehicle follows, and the clock starts at MISSION_START."""
LATE_TOL = 0.10
"""... and at most this fraction (plus EARLY_TOL_S) later: the vehicle lags its reference."""


def test_inspection_routes_fly_and_serve_every_point(tmp_path: Path) -> None:
    # at 4 m/s instead of the file's 1 m/s, with holds of 1 and 2 s instead of 5 and 10 s:
    # the same kind of routes in a third of the simulated time
    fast = tmp_path / "inspection_fast.toml"
    text = INSPECTION.read_text()
    assert "cruise_speed_mps = 1.0" in text and "service_s = 10.0" in text
    text = text.replace("cruise_speed_mps = 1.0", "cruise_speed_mps = 4.0")
    fast.write_text(text.replace("service_s = 10.0", "service_s = 2.0").replace(
        "service_s = 5.0", "service_s = 1.0"))  # fmt: skip
    mission = load_mission(fast)
    out = tmp_path / "run"
    # a loaded machine runs the simulator far below SPEED: a wall-clock limit of its own
    proc = gcs("fly", str(fast), "--speed", str(SPEED), "--out", str(out), "--json",
               "--timeout", str(WALL_LIMIT_S), timeout_s=WALL_LIMIT_S + 120.0)  # fmt: skip
    assert_no_traceback(proc)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout)
    assert report["outcome"] == "success"
    plan = json.loads((out / "plan.json").read_text())
    planned = {g: a for a, r in plan["routes"].items() for g in r["goals"]}
    agents = {a.id: a for a in mission.agents}
    tracks = {
        a.id: read_track(out / f"{a.id}_sys{i + 1}.tlog", mission.world.geo_origin)
        for i, a in enumerate(mission.agents)
    }
    radius = mission.flight.acceptance_radius_m + 0.15
    for goal in mission.goals:
        entry = report["goals"][goal.id]
        who = entry["served_by"]
        assert who == planned[goal.id] == entry["planned_for"], (goal.id, entry)
        assert set(goal.requires) <= set(agents[who].capabilities), goal.id
        assert goal.payload_kg <= agents[who].payload_kg, goal.id
        started_s = entry["t_served_s"] - goal.service_s  # the service began then (at most)
        assert goal.earliest_s - HOLD_TOL_S <= started_s <= goal.latest_s, (goal.id, entry)
        t = np.array([s.t_boot_s for s in tracks[who]])
        p = np.array([s.p_world_m for s in tracks[who]])
        near = np.linalg.norm(p - np.array(goal.position_m), axis=1) <= radius
        assert near.any(), f"{goal.id} never reached by {who}"
        # the longest stay near the goal is its hold
        edges = np.flatnonzero(np.diff(np.concatenate([[0], near.astype(int), [0]])))
        stays = [t[min(b, len(t)) - 1] - t[a] for a, b in zip(edges[::2], edges[1::2], strict=True)]
        assert max(stays) >= goal.service_s - HOLD_TOL_S, f"{goal.id} held {max(stays):.1f} s"
    for v in report["vehicles"]:
        assert v["landed"] and not v["crashed"], v
        assert sorted(v["served"]) == sorted(v["route"]) and v["endurance_left_s"] > 0, v
    for goal_id, entry in report["goals"].items():
        planned_s, served_s = entry["t_planned_s"], entry["t_served_s"]
        assert planned_s - EARLY_TOL_S <= served_s, (goal_id, entry)
        assert served_s <= planned_s * (1 + LATE_TOL) + EARLY_TOL_S, (goal_id, entry)
    windowed = [g for g in mission.goals if np.isfinite(g.latest_s)]
    assert len(windowed) == 2  # the mission's two time windows were checked above
