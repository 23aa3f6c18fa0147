"""The door and crossing missions flown on sitl-sim with their schedules: six vehicles through
one 2 m door, and two streams of three through one crossing, keep at least
``separation_m - 0.05`` between centres, measured from the run's tracks."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
from fly_support import ROOT, assert_no_traceback, gcs

from gcs.link.tlog import read_track
from gcs.mission.spec import load_mission

DOOR = ROOT / "missions" / "door_6uav.toml"
CROSSING = ROOT / "missions" / "crossing_6uav.toml"


def flown_min_separation_m(run: Path, mission_path: Path) -> tuple[float, str]:
    """Smallest distance between two vehicles' recorded centres at the same wall time."""
    geo = load_mission(mission_path).world.geo_origin
    tracks = {}
    for tlog in sorted(run.glob("*_sys*.tlog")):
        samples = read_track(tlog, geo)
        t = np.array([s.t_wall_s for s in samples])
        p = np.array([s.p_world_m for s in samples])
        tracks[tlog.name.split("_")[0]] = (t, p)
    t0 = max(t[0] for t, _ in tracks.values())
    t1 = min(t[-1] for t, _ in tracks.values())
    grid = np.arange(t0, t1, 0.01)
    at = {
        a: np.stack([np.interp(grid, t, p[:, k]) for k in range(3)], axis=1)
        for a, (t, p) in tracks.items()
    }
    best, pair = np.inf, ""
    for a, b in itertools.combinations(sorted(at), 2):
        d = float(np.linalg.norm(at[a] - at[b], axis=1).min())
        if d < best:
            best, pair = d, f"{a}-{b}"
    return best, pair


@pytest.mark.parametrize("mission", [DOOR, CROSSING], ids=["door", "crossing"])
def test_mission_flies_apart(tmp_path: Path, mission: Path) -> None:
    run = tmp_path / "run"
    proc = gcs("fly", str(mission), "--speed", "5", "--out", str(run), timeout_s=240)
    assert_no_traceback(proc)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    plan = json.loads((run / "plan.json").read_text())
    assert any(s["start_delay_s"] > 0 for s in plan["schedule"].values())
    sep = load_mission(mission).flight.separation_m
    flown, pair = flown_min_separation_m(run, mission)
    print(f"flown minimum separation {flown:.3f} m ({pair})")
    assert flown >= sep - 0.05, (flown, pair)
