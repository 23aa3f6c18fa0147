"""The prediction against a real sitl-sim flight: ``gcs fly`` flies one vehicle around two
pillars, and its recorded track is compared with the predicted trajectory in time.

The along-track timing error is measured the way the schedule uses the prediction: for each
flown sample while the vehicle moves, the predicted time at which the predicted track
passes closest to it, against the time it was flown (both from the vehicle's MISSION_START,
the command's send time mapped onto the vehicle's boot clock). The worst error must stay
inside the profile's ``timing_margin_s``, which the conflict check allows for.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from fly_support import DATA, assert_no_traceback, gcs

from gcs.mission.spec import load_mission
from gcs.planning.deconflict.legs import path_legs
from gcs.planning.deconflict.predict import predict
from gcs.planning.deconflict.profile import VehicleProfile
from gcs.planning.deconflict.schedule import land_z_m
from gcs.planning.plan_types import PathPlan
from gcs.planning.world import VoxelWorld

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

MISSION = DATA / "deconflict_track_1v.toml"
MISSION_START = 300


def _flown(tlog: Path, mission_path: Path) -> tuple[float, np.ndarray, np.ndarray]:
    """(mission start on the boot clock, boot times (n,), world positions (n, 3))."""
    from pymavlink import mavutil

    geo = load_mission(mission_path).world.geo_origin
    log = mavutil.mavlogfile(str(tlog))
    walls, boots, points = [], [], []
    start_wall = None
    while (msg := log.recv_match()) is not None:
        kind = msg.get_type()
        if kind == "COMMAND_LONG" and msg.command == MISSION_START and start_wall is None:
            start_wall = msg._timestamp
        if kind == "GLOBAL_POSITION_INT" and msg.get_srcComponent() == 1:
            walls.append(msg._timestamp)
            boots.append(msg.time_boot_ms / 1000.0)
            points.append(geo.global_to_world(msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0))
    log.close()
    assert start_wall is not None
    t0 = float(np.interp(start_wall, walls, boots))
    return t0, np.asarray(boots), np.asarray(points, dtype=np.float64)


def test_flown_track_matches_the_prediction(tmp_path: Path) -> None:
    run = tmp_path / "run"
    proc = gcs("fly", str(MISSION), "--speed", "5", "--out", str(run), timeout_s=180)
    assert_no_traceback(proc)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    plan = json.loads((run / "plan.json").read_text())
    mission = load_mission(MISSION)
    raw = plan["paths"]["A1"]
    path = PathPlan(
        "A1", raw["goal"], raw["cost"], tuple(tuple(v) for v in raw["voxels"]),  # type: ignore[misc]
        tuple(tuple(w) for w in raw["waypoints_m"]), raw["length_m"], raw["min_clearance_m"],  # type: ignore[misc]
    )  # fmt: skip
    start, goal = mission.agents[0].start_m, mission.goals[0].position_m
    world = VoxelWorld.from_spec(mission.world)
    legs = path_legs(
        path, start, goal, mission.flight, land_z_m=land_z_m(world, mission, goal, start)
    )
    profile = VehicleProfile.from_flight(mission.flight)
    predicted = predict(legs, profile)
    assert plan["schedule"]["A1"]["waypoint_times_s"] == [
        round(t, 2) for t in predicted.waypoint_times_s
    ]
    t0, boots, points = _flown(next(run.glob("A1_*.tlog")), MISSION)
    times = np.arange(0.0, predicted.end_s + 5.0, 0.02)
    pred = predicted.at(times)
    speed = np.linalg.norm(np.gradient(pred, 0.02, axis=0), axis=1)
    errors = []
    for t, p in zip(boots - t0, points, strict=True):
        if not 0.0 <= t <= predicted.end_s:
            continue
        window = np.abs(times - t) < 5.0
        k = int(np.argmin(np.linalg.norm(pred[window] - p, axis=1)))
        if speed[window][k] > 0.3:
            errors.append(t - times[window][k])
    assert len(errors) > 100
    worst = float(np.max(np.abs(errors)))
    print(f"worst along-track timing error {worst:.2f} s over {len(errors)} samples")
    assert worst < profile.timing_margin_s, worst
    # and where it ends: landed within the landing tolerance of the goal, on the ground
    assert np.hypot(*(points[-1][:2] - np.asarray(goal[:2]))) < 0.25
    assert abs(points[-1][2] - legs.land_z_m) < 0.1  # type: ignore[operator]
