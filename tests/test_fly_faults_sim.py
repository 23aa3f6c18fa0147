"""Faults made by sitl-sim itself: MAV_CMD_INJECT_FAILURE (link lost, then restored) in
flight, and a signed fleet flown by ``gcs fly --signing-key-file``."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import pytest
from fly_support import DATA, assert_no_traceback, gcs, tlog_messages

from gcs.core import events as ev
from gcs.core.fleet import FleetCore
from gcs.link import commands
from gcs.mission.spec import load_mission
from sitl_sim import Fleet

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

MAV_CMD_INJECT_FAILURE = 420
UNIT_MAVLINK_SIGNAL, TYPE_OK, TYPE_OFF = 105, 0, 1
MAV_CMD_DO_SET_MODE = 176


def test_injected_link_loss_is_detected_goal_reassigned_and_the_returning_vehicle_held(
    tmp_path: Path,
) -> None:
    mission = load_mission(DATA / "fly_3v2g.toml")
    events: list[ev.Event] = []
    bus = ev.EventBus()
    bus.subscribe(events.append)
    core = FleetCore(mission, bus)
    sim = Fleet(mission.path, speed=5, log_dir=tmp_path).start()  # failure injection allowed
    try:
        core.connect([v.pymavlink_url for v in sim.vehicles], 60.0)
        plan = core.plan()
        victim = sorted(plan.paths)[0]
        sysid, goal = core.runs[victim].sysid, plan.paths[victim].goal
        core.upload()
        core.go()
        assert core.wait(lambda: core.runs[victim].airborne, 30.0)
        assert core.link is not None
        link = core.link
        commands.hold(link, sysid)  # silent, it would fly on: it hovers until landed
        commands.send_command(
            link, sysid, MAV_CMD_INJECT_FAILURE, (UNIT_MAVLINK_SIGNAL, TYPE_OFF, 0)
        )
        t_off = time.time()

        def restore(e: ev.Event) -> None:
            if isinstance(e, ev.Reassigned):  # the vehicle comes back at once
                threading.Timer(0.1, lambda: commands.send_command(
                    link, sysid, MAV_CMD_INJECT_FAILURE, (UNIT_MAVLINK_SIGNAL, TYPE_OK, 0),
                    timeout_s=0.5, retries=5)).start()  # fmt: skip

        bus.subscribe(restore)
        success, reason = core.fly_until_done(120.0, reassign=True)
        returned_in_flight = core.runs[victim].returned
        on_ground_at_end = core.link.snapshot(sysid).on_ground
    finally:
        core.close()
        sim.stop()
    (lost,) = [e for e in events if isinstance(e, ev.VehicleLost)]
    # never declared lost early; late only by a stall of the poll loop (a loaded machine)
    assert lost.agent == victim and 2.8 <= lost.t_unix_s - t_off <= 6.0
    assert lost.silent_s >= 3.0
    assert success, reason
    (re,) = core.reassignments
    taker = next(a for a, g in re.new_assignment.items() if g == goal)
    assert taker != victim and core.runs[taker].goal_reached
    assert [e.agent for e in events if isinstance(e, ev.VehicleReturned)] == [victim]
    assert any(isinstance(e, ev.Alert) and "holding it" in e.message for e in events)
    assert victim not in re.new_assignment and not core.runs[victim].goal_reached
    # back (hovering) before the spare reached the goal: held, landed at the end of the flight
    assert returned_in_flight and core.runs[victim].held
    assert any(isinstance(e, ev.Alert) and f"landing held {victim}" in e.message for e in events)
    assert on_ground_at_end and "did not land" not in reason
    # the core's own hold went out to the returned vehicle (its tlog: DO_SET_MODE after return)
    (back,) = [e for e in events if isinstance(e, ev.VehicleReturned)]
    tlog = sim.vehicle(sysid).tlog_path
    holds = [
        m for m in tlog_messages(tlog)
        if m.get_type() == "COMMAND_LONG" and m.command == MAV_CMD_DO_SET_MODE
        and m._timestamp >= back.t_unix_s - 0.2
    ]  # fmt: skip
    assert holds, "the core never sent the returned vehicle a hold"


def test_gcs_flies_a_signed_fleet_with_the_key(tmp_path: Path) -> None:
    key = tmp_path / "fleet.key"
    key.write_text("a passphrase for the fleet\n")
    out = tmp_path / "run"
    proc = gcs("fly", str(DATA / "fly_2v2g.toml"), "--speed", "20",
               "--signing-key-file", str(key), "--out", str(out), "--json")  # fmt: skip
    assert_no_traceback(proc)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout)
    assert all(v["goal_reached"] and v["landed"] for v in report["vehicles"])
    for path in out.rglob("*"):  # the passphrase is in no output file
        if path.is_file() and path.suffix in (".json", ".jsonl", ".log", ".plan", ".waypoints"):
            assert "passphrase for the fleet" not in path.read_text(errors="replace"), path
    assert "passphrase for the fleet" not in proc.stdout + proc.stderr
