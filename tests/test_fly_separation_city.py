"""``missions/city_16uav.toml`` flown by ``gcs fly`` on sitl-sim in wind, gusts and noise on
the reported positions: every goal served, no contact, and at least ``separation_m - 0.05``
between the recorded centres of every pair (issue 11's "Done when" for the city map)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from deconflict_support import flown_min_separation_m
from fly_support import ROOT, assert_no_traceback, gcs

from gcs.mission.spec import load_mission

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

CITY = ROOT / "missions" / "city_16uav.toml"
SIM = """
[sim]
wind_mps = [0.8, -0.5, 0.0]
gust_mps = 0.3
gps_noise_m = 0.05
seed = 16
"""


@pytest.mark.timeout(900)  # about a minute on a quiet machine; 16 vehicles crawl on a busy one
def test_city_16_flies_apart_in_wind_and_noise(tmp_path: Path) -> None:
    mission = tmp_path / "city_16uav_wind.toml"
    mission.write_text(CITY.read_text() + SIM)
    sim = load_mission(mission).sim
    assert sim.gps_noise_m > 0 and sim.gust_mps > 0 and any(sim.wind_mps)
    run = tmp_path / "run"
    # --timeout: the wall-clock limit, not the mission's 300 s / speed (a loaded machine
    # steps 16 vehicles slower than 5x real time; the schedule is in simulated time)
    proc = gcs(
        "fly", str(mission), "--speed", "5", "--timeout", "600", "--out", str(run), timeout_s=840
    )
    assert_no_traceback(proc)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    report = json.loads((run / "report.json").read_text())
    assert report["outcome"] == "success"
    assert not [v["agent"] for v in report["vehicles"] if v.get("crashed")]
    sep = load_mission(mission).flight.separation_m
    flown, pair = flown_min_separation_m(run, mission)
    print(f"flown minimum separation {flown:.3f} m ({pair})")
    assert flown >= sep - 0.05, (flown, pair)
    assert report["separation"]["min_centre_distance_m"] >= sep - 0.05
