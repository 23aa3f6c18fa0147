"""Live re-assignment on real sitl-sim vehicles: a vehicle whose link goes silent in flight
is declared lost within the heartbeat timeout and its goal is flown by another vehicle."""

from __future__ import annotations

import json
import time
from contextlib import ExitStack
from pathlib import Path

import pytest
from fly_support import DATA, relay_fleet

from gcs.core import events as ev
from gcs.core.fleet import FleetCore
from gcs.core.reporting import write_report
from gcs.mission.spec import load_mission
from gcs.run.folder import RunFolder
from sitl_sim import Fleet

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

MISSION = DATA / "fly_3v2g.toml"


def test_lost_vehicle_goal_is_flown_by_the_spare(tmp_path: Path) -> None:
    """3 vehicles, 2 goals: A3 is a spare on the ground; the first vehicle to be assigned
    goes silent (its relay drops everything) after take-off; the spare takes its goal."""
    mission = load_mission(MISSION)
    events: list[ev.Event] = []
    bus = ev.EventBus()
    bus.subscribe(events.append)
    core = FleetCore(mission, bus, lost_after_s=3.0)
    with ExitStack() as stack:
        fleet = stack.enter_context(Fleet(MISSION, speed=5, log_dir=tmp_path / "sim"))
        relays, urls = relay_fleet(stack, fleet)  # each relay takes the vehicle's API port
        core.connect(urls, 60.0)
        stack.callback(core.close)
        plan = core.plan()
        victim = sorted(plan.paths)[0]
        victim_goal = plan.paths[victim].goal
        core.upload()
        core.go()
        assert core.wait(lambda: core.runs[victim].airborne, 30.0)
        relays[core.runs[victim].sysid - 1].loss = 1.0
        t_silent = time.monotonic()
        success, reason = core.fly_until_done(120.0, reassign=True)
        folder = RunFolder.create(tmp_path / "run")
        write_report(core, folder, success, reason)
    lost = [e for e in events if isinstance(e, ev.VehicleLost)]
    assert [e.agent for e in lost] == [victim]
    silent_for_s = lost[0].t_unix_s - (time.time() - (time.monotonic() - t_silent))
    # never before the 3 s timeout; late only by a stall of the poll loop (loaded machine)
    assert 2.8 <= silent_for_s <= 6.0 and lost[0].silent_s >= 3.0
    assert success, reason
    assert len(core.reassignments) == 1
    re = core.reassignments[0]
    taker = next(a for a, g in re.new_assignment.items() if g == victim_goal)
    assert taker != victim and core.runs[taker].goal_reached
    assert victim_goal in core.reached_goals
    report = json.loads((tmp_path / "run" / "report.json").read_text())
    (rec,) = report["reassignments"]
    assert rec["reason"] == f"{victim} was lost (no heartbeat)"
    assert rec["new_assignment"][taker] == victim_goal and rec["costs"][taker] > 0
    assert rec["old_assignment"][victim] == victim_goal
    entry = next(v for v in report["vehicles"] if v["agent"] == victim)
    assert entry["lost"] and not entry["goal_reached"]
    assert sorted(report["reached_goals"]) == sorted(g.id for g in mission.goals)
    assert (tmp_path / "run" / "report.png").stat().st_size > 10_000


def test_reused_vehicle_takes_off_again_for_the_unserved_goal(tmp_path: Path) -> None:
    """Two vehicles, three goals, reuse_vehicles = true: the first to land at its goal takes
    off again for the third; gcs fly ends with every goal reached."""
    from fly_support import assert_no_traceback, gcs

    out = tmp_path / "run"
    proc = gcs("fly", str(DATA / "fly_2v3g_reuse.toml"), "--speed", "20", "--out", str(out),
               "--json")  # fmt: skip
    assert_no_traceback(proc)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout)
    assert sorted(report["reached_goals"]) == ["T1", "T2", "T3"]
    (rec,) = report["reassignments"]
    assert rec["reason"] == "vehicle(s) free for unserved goal(s)"
    (agent,) = rec["new_assignment"]
    entry = next(v for v in report["vehicles"] if v["agent"] == agent)
    assert entry["earlier_goals"] and entry["goal_reached"] and entry["landed"]
    assert "RE-ASSIGNED" in proc.stderr
