"""A vehicle that crashed is a wreck, not a success: ``gcs fly`` on real sitl-sim vehicles
with a motor failure injected (MAV_CMD_INJECT_FAILURE) into A1 while it takes off.

- The paper mission plus a spare vehicle: the spare serves A1's goal; exit 3, outcome
  "served_with_losses", the reason names A1's crash in the vehicle's own words.
- Two vehicles, two goals, no spare: A1's goal is not served; exit 1, outcome "failed".
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import pytest
from fly_support import DATA, PAPER, fly_and_act

from sitl_sim import Fleet

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

SPARE = '\n[[agents]]\nid = "A5"\nstart_m = [4.0, 3.5, 0.0]\n'


def _fly_with_motor_failure(
    tmp_path: Path, mission: Path, *extra: str
) -> tuple[subprocess.CompletedProcess[str], dict[str, Any], list[dict[str, Any]]]:
    """``gcs fly --connect`` a Fleet of the mission; A1's motors fail as it climbs."""
    out = tmp_path / "run"
    with Fleet(mission, speed=5, log_dir=tmp_path / "sim") as fleet:
        a1 = fleet.vehicle(1)
        start_z = a1.position_world_m[2]

        def climbing() -> bool:
            truth = a1.truth()
            return truth.in_air and truth.position_world_m[2] > start_z + 0.6

        args = ["fly", str(mission), "--connect", fleet.vehicles[0].gcs_pymavlink_url,
                "--timeout", "150", "--out", str(out), "--json", *extra]  # fmt: skip
        done = fly_and_act(
            tmp_path, args, climbing, lambda: fleet.inject(1, "motor", "off"), "A1 climbing",
            timeout_s=150.0,
        )  # fmt: skip
        assert a1.crashed
    events = [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines()]
    return done, json.loads(done.stdout), events


def test_a_crash_whose_goal_a_spare_serves_exits_3_served_with_losses(tmp_path: Path) -> None:
    mission = tmp_path / "paper_plus_spare.toml"
    mission.write_text(PAPER.read_text() + SPARE)
    proc, report, events = _fly_with_motor_failure(tmp_path, mission)
    assert proc.returncode == 3, proc.stderr[-3000:]
    assert report["outcome"] == "served_with_losses" and report["success"] is False
    assert report["reason"].startswith("goals served, with losses: A1 crashed ("), report["reason"]
    assert "motor failure" in report["reason"]  # the vehicle's own STATUSTEXT
    (loss,) = report["losses"]
    assert loss["agent"] == "A1" and loss["what"] == "crashed"
    vehicles = {v["agent"]: v for v in report["vehicles"]}
    assert vehicles["A1"]["crashed"] and "motor failure" in vehicles["A1"]["crash_reason"]
    a1_goal = report["reassignments"][0]["old_assignment"]["A1"]
    taker = next(a for a, g in report["reassignments"][0]["new_assignment"].items() if g == a1_goal)
    assert taker != "A1" and vehicles[taker]["goal_reached"] and vehicles[taker]["landed"]
    assert sorted(report["reached_goals"]) == ["T1", "T2", "T3", "T4"]
    (ended,) = [e for e in events if e["event"] == "flight_ended"]
    assert ended["outcome"] == "served_with_losses" and ended["success"] is False
    assert "flight NOT a success: goals served, with losses: A1 crashed" in proc.stderr


def test_a_crash_that_leaves_a_goal_unserved_exits_1_failed(tmp_path: Path) -> None:
    proc, report, events = _fly_with_motor_failure(tmp_path, DATA / "fly_2v2g.toml")
    assert proc.returncode == 1, proc.stderr[-3000:]
    assert report["outcome"] == "failed" and report["success"] is False
    assert [x["agent"] for x in report["losses"]] == ["A1"]
    assert {v["agent"]: v["crashed"] for v in report["vehicles"]} == {"A1": True, "A2": False}
    (ended,) = [e for e in events if e["event"] == "flight_ended"]
    assert ended["outcome"] == "failed"
