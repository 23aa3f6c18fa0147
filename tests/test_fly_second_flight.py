"""A second flight of the same vehicles (as bench/soak.py flies round after round): a vehicle
that landed in AUTO.MISSION is put in AUTO.LOITER before its new mission is uploaded and before
it is armed again, so it does not start (and, at a high --speed, finish) that mission before
MISSION_START; each mission is flown exactly once and every goal is seen reached. A vehicle
still armed from its landing (its COM_DISARM_LAND timer running) is disarmed and armed afresh,
so it does not disarm during the second flight's pad delay. Real sitl-sim, real MAVLink."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest
from fly_support import DATA

from gcs.core import events as ev
from gcs.core.fleet import FleetCore
from gcs.mission.spec import Goal, load_mission
from gcs.planning.plan import plan_mission
from sitl_sim import Fleet

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes


def test_a_second_flight_starts_on_mission_start_and_flies_once(tmp_path: Path) -> None:
    first = load_mission(DATA / "fly_2v2g.toml")
    bus = ev.EventBus()
    with Fleet(first.path, speed=20, log_dir=tmp_path) as fleet:
        core = FleetCore(first, bus)
        core.connect([v.pymavlink_url for v in fleet.vehicles], 60.0)
        core.set_plan(plan_mission(first))
        core.upload()
        core.go()
        ok, reason = core.fly_until_done(120.0)
        assert ok, reason
        link = core.link
        assert link is not None
        assert all(link.snapshot(r.sysid).mode == "AUTO.MISSION" for r in core.runs.values())
        # back to the launch pads, from where each vehicle landed
        agents = tuple(
            replace(a, start_m=link.snapshot(core.runs[a.id].sysid).p_world_m or a.start_m)
            for a in first.agents
        )
        goals = tuple(Goal(f"P{k}", (a.start_m[0], a.start_m[1], 0.6))
                      for k, a in enumerate(first.agents))  # fmt: skip
        second = replace(first, agents=agents, goals=goals)
        again = FleetCore(second, bus)
        again.link = link
        again.set_plan(plan_mission(second))
        again.upload()
        again.go()
        ok, reason = again.fly_until_done(120.0)
        assert ok, reason  # every goal of the second flight seen reached, then landed
        core.close()
    for v in fleet.vehicles:
        log = [json.loads(line) for line in v.log_path.read_text().splitlines()]
        assert sum(e.get("text") == "Mission finished" for e in log) == 2, v.sysid  # once each
        # never armed in (or sent a mission while armed in) AUTO.MISSION: each flight starts
        # with MISSION_START, and no item is reached before it
        assert not [e for e in log if e["event"] == "state" and e.get("command") == 400
                    and e["mode"] == "AUTO.MISSION"]  # fmt: skip
        second = [e for e in log if e["event"] == "mission"][1]["t_s"]
        after = [e for e in log if e["t_s"] >= second]
        start = next((k for k, e in enumerate(after) if e.get("command") == 300), None)
        assert start is not None, "the second flight started without MISSION_START"
        assert not any(e["event"] == "item_reached" for e in after[:start]), after[: start + 1]
