"""A routes mission flown by ``gcs fly`` on real sitl-sim vehicles (loopback UDP), one of which
loses its motors mid-route (MAV_CMD_INJECT_FAILURE) right after serving its first goal: the
others hold in the air at once, the goals left are routed again among them from where they
hold, and they fly on, serve them and land on their own pads. Exit 3 (goals served, with
losses); report.json says who served what. With re-routing off (``--no-reassign``) the same
loss leaves those goals unserved: exit 1."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from fly_support import DATA, fly_and_act, gcs

from sitl_sim import Fleet

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

ROUTES = DATA / "routes_3v9g.toml"


def _events(out: Path) -> list[dict[str, Any]]:
    path = out / "events.jsonl"
    if not path.exists():
        return []
    lines = path.read_text().splitlines()
    return [json.loads(x) for x in lines[:-1]] if lines else []  # the last may be partial


def _fly_losing_a1(tmp_path: Path, *extra: str) -> tuple[int, dict[str, Any], list[Any]]:
    """``gcs fly --connect`` a Fleet of the mission; A1's motors fail once it served a goal."""
    out = tmp_path / "run"

    def a1_served() -> bool:
        return any(e["event"] == "goal_served" and e["agent"] == "A1" for e in _events(out))

    with Fleet(ROUTES, speed=8, log_dir=tmp_path / "sim") as fleet:
        url = fleet.vehicles[0].gcs_pymavlink_url
        args = ["fly", str(ROUTES), "--connect", url, "--out", str(out), "--json", *extra]
        done = fly_and_act(
            tmp_path, args, a1_served, lambda: fleet.inject(1, "motor", "off"), "A1 serving a goal"
        )
        assert fleet.vehicle(1).crashed
    return done.returncode, json.loads(done.stdout), _events(out)


def test_a_vehicle_lost_mid_route_has_its_goals_rerouted_and_served(tmp_path: Path) -> None:
    code, report, events = _fly_losing_a1(tmp_path)
    assert code == 3, report["reason"]
    assert report["outcome"] == "served_with_losses"
    goals = report["goals"]
    assert all(g["served_by"] is not None for g in goals.values()), goals
    a1_planned = [g for g, v in goals.items() if v["planned_for"] == "A1"]
    a1_served = [g for g, v in goals.items() if v["served_by"] == "A1"]
    assert len(a1_served) >= 1 and len(a1_planned) > len(a1_served)
    for g in set(a1_planned) - set(a1_served):  # served by another vehicle, later
        assert goals[g]["served_by"] in ("A2", "A3")
    (rerouted,) = [e for e in events if e["event"] == "rerouted"]
    assert "A1 crashed" in rerouted["reason"]
    assert set(rerouted["routes"]) <= {"A2", "A3"}
    assert set(a1_planned) - set(a1_served) <= {g for r in rerouted["routes"].values() for g in r}
    (loss,) = report["losses"]
    assert loss["agent"] == "A1" and loss["what"] == "crashed"
    vehicles = {v["agent"]: v for v in report["vehicles"]}
    # re-routed in the air: A2 and A3 held at the loss, and landed only after the re-routing
    (held,) = [e for e in events if e["event"] == "info" and "hold to re-route" in e["message"]]
    assert held["message"] == "A1 crashed: A2, A3 hold to re-route"
    landings = [e for e in events if e["event"] == "landed"]
    assert {e["agent"] for e in landings} == {"A2", "A3"}
    assert landings[0]["t"] > rerouted["t"]  # no landing before the re-routing
    assert rerouted["t"] > held["t"]
    for aid in ("A2", "A3"):  # on their own pads, not where they held
        v = vehicles[aid]
        assert v["landed"] and v["landed_offset_m"] < 0.5, v


def test_without_rerouting_the_lost_vehicles_goals_stay_unserved(tmp_path: Path) -> None:
    code, report, events = _fly_losing_a1(tmp_path, "--no-reassign")
    assert code == 1, report["reason"]
    assert report["outcome"] == "failed"
    unserved = sorted(g for g, v in report["goals"].items() if v["served_by"] is None)
    assert unserved and all(report["goals"][g]["planned_for"] == "A1" for g in unserved)
    assert "goal(s) not served: " in report["reason"] and "A1 crashed" in report["reason"]
    assert not [e for e in events if e["event"] == "rerouted"]
    # an ended routes flight is not resumed (exit 2, said why)
    resumed = gcs("fly", "--resume", str(tmp_path / "run"), timeout_s=60.0)
    assert resumed.returncode == 2 and "nothing to resume" in resumed.stderr
