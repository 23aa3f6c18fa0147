"""The door and crossing missions flown on sitl-sim with their schedules: six vehicles through
one 2 m door, and two streams of three through one crossing, keep at least
``separation_m - 0.05`` between centres, measured from the run's tracks."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from deconflict_support import flown_min_separation_m
from fly_support import ROOT, assert_no_traceback, gcs

from gcs.mission.spec import load_mission

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

DOOR = ROOT / "missions" / "door_6uav.toml"
CROSSING = ROOT / "missions" / "crossing_6uav.toml"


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
