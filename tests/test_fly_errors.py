"""`gcs fly` failures: clear one-line messages, the right exit code, outputs still written."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fly_support import DATA, ROOT, assert_no_traceback, gcs, load_run, wait_for
from lifecycle_support import all_airborne

from gcs.core import events as ev
from gcs.core.fleet import FleetCore
from gcs.core.mission_build import build_vehicle_mission, mission_from_items
from gcs.frames import degE7
from gcs.mission.interchange import write_qgc_plan
from gcs.mission.items import MissionItem
from gcs.mission.spec import Mission, load_mission
from gcs.planning.plan import plan_mission
from sitl_sim import Fleet
from sitl_sim.process.ports import reserve_block

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes


def test_vehicle_that_never_appears_is_named(tmp_path: Path) -> None:
    """A 2-vehicle sim, a 3-agent mission: system id 3 never sends a heartbeat."""
    with Fleet(DATA / "fly_2v2g.toml", speed=20, log_dir=tmp_path / "sim") as fleet:
        proc = gcs(
            "fly", str(DATA / "fly_3v2g.toml"), "--connect", fleet.vehicles[0].gcs_pymavlink_url,
            "--connect-timeout", "3", "--out", str(tmp_path / "run"),
        )  # fmt: skip
    assert_no_traceback(proc)
    assert proc.returncode == 1
    assert "no heartbeat from system id(s) 3 after 3 s" in proc.stderr
    report = json.loads((tmp_path / "run" / "report.json").read_text())
    assert report["success"] is False and "system id(s) 3" in report["reason"]


def test_unreachable_goal_is_reported_before_anything_starts(tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = gcs("fly", str(DATA / "fly_unreachable.toml"), "--out", str(out))
    assert_no_traceback(proc)
    assert proc.returncode == 2
    assert "T2 cannot be reached" in proc.stderr and "--allow-partial" in proc.stderr
    assert not (out / "sim").exists()  # the simulator was never started


def test_allow_partial_flies_the_reachable_goals(tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = gcs(
        "fly", str(DATA / "fly_unreachable.toml"), "--allow-partial", "--speed", "20",
        "--timeout", "90", "--out", str(out), "--json",
    )  # fmt: skip
    assert_no_traceback(proc)
    assert proc.returncode == 0, proc.stderr[-2000:]
    report = json.loads(proc.stdout)
    run = load_run(out)
    assert run["plan"]["unserved_goals"] == ["T2"]
    ready = next(e for e in run["events"] if e["event"] == "plan_ready")
    assert ready["unreachable_goals"] == ["T2"]
    flown = [v for v in report["vehicles"] if v["goal"] is not None]
    assert [v["goal"] for v in flown] == ["T1"]
    assert flown[0]["goal_reached"] and flown[0]["final_distance_to_goal_m"] <= 0.4


def test_bad_mission_files_exit_2_without_traceback(tmp_path: Path) -> None:
    broken = tmp_path / "broken.toml"
    broken.write_text("[world\nbounds_min_m = 3\n")
    garbage = tmp_path / "garbage.plan"
    garbage.write_text("this is not a plan")
    cases = [
        (["fly", str(broken)], "broken.toml"),
        (["fly", str(tmp_path / "missing.toml")], "missing.toml"),
        (["fly", str(DATA / "fly_2v2g.toml"), "--mission-file", str(garbage)], "garbage.plan"),
        (["fly", str(DATA / "fly_2v2g.toml"), "--speed", "0"], "--speed"),
        (["fly", str(DATA / "fly_2v2g.toml"), "--connect", "tcp:1.2.3.4"], "tcp:1.2.3.4"),
    ]
    for args, needle in cases:
        proc = gcs(*args)
        assert_no_traceback(proc)
        assert proc.returncode == 2, (args, proc.stderr)
        assert "gcs: error:" in proc.stderr and needle in proc.stderr, proc.stderr


def test_ctrl_c_holds_then_lands_and_writes_every_output(tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs", "fly", str(DATA / "fly_2v3g.toml"), "--speed", "1",
         "--out", str(out)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:  # in the air, short of the goals (state.json), whatever the machine's speed
        wait_for(lambda: all_airborne(out), 150.0, "every vehicle in the air")
    except AssertionError:
        proc.kill()
        raise
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert "Traceback" not in stderr, stderr
    assert proc.returncode == 1
    run = load_run(out)
    assert run["report"]["reason"] == "interrupted by the operator"
    actions = [(e["action"], e["ok"]) for e in run["events"] if e["event"] == "command_result"]
    assert ("hold", True) in actions and ("land", True) in actions
    assert actions.index(("hold", True)) < actions.index(("land", True))
    for v in run["report"]["vehicles"]:
        assert v["landed"] and not v["goal_reached"], v
    assert (out / "report.png").exists() and len(list(out.glob("*.tlog"))) == 2
    assert f"report: {out / 'report.json'}" in stdout


def _into_pillar(mission: Mission) -> list[MissionItem]:
    """Take off above A1's pad, fly into the pillar at the origin, land."""
    geo = mission.world.geo_origin
    points = [(-2.2, -2.6, 1.0), (0.0, 0.0, 1.0), (0.0, 0.0, 1.0)]
    items = []
    for seq, (command, p) in enumerate(zip((22, 16, 21), points, strict=True)):
        lat, lon, alt = geo.world_to_global(np.array(p))
        items.append(MissionItem(seq, command, lat_e7=degE7(lat), lon_e7=degE7(lon), alt_m=alt))
    return items


def test_crash_in_flight_is_reported(tmp_path: Path) -> None:
    """A hand-made .plan that flies into the pillar: the vehicle crashes, the flight fails."""
    mission = load_mission(DATA / "fly_2v2g.toml")
    home = mission.world.geo_origin.world_to_global(np.zeros(3))
    plan = write_qgc_plan(tmp_path / "into_pillar.plan", _into_pillar(mission), home)
    out = tmp_path / "run"
    proc = gcs(
        "fly", str(DATA / "fly_2v2g.toml"), "--mission-file", str(plan), "--speed", "20",
        "--timeout", "60", "--out", str(out), "--json",
    )  # fmt: skip
    assert_no_traceback(proc)
    assert proc.returncode == 1
    report = json.loads(proc.stdout)
    crashed = {v["agent"]: v["crashed"] for v in report["vehicles"]}
    assert crashed == {"A1": True, "A2": False}
    assert report["reason"] == "vehicle(s) A1 crashed or were lost"
    kinds = [e["event"] for e in load_run_events(out)]
    assert "vehicle_crashed" in kinds
    assert any(k == "statustext" for k in kinds)


def test_timeout_lands_every_vehicle_and_fails(tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = gcs(
        "fly", str(DATA / "fly_2v2g.toml"), "--speed", "1", "--timeout", "1.5",
        "--out", str(out), "--json", "--no-deconflict",  # no start delay: both take off at once
    )  # fmt: skip
    assert_no_traceback(proc)
    assert proc.returncode == 1
    report = json.loads(proc.stdout)
    assert report["reason"] == "timed out after 1.5 s"
    assert all(v["landed"] and not v["goal_reached"] for v in report["vehicles"])


def load_run_events(run_dir: Path) -> list[dict[str, Any]]:
    """The events journal of a run folder without plan.json (a flown .plan file)."""
    lines = (run_dir / "events.jsonl").read_text().splitlines()
    return [json.loads(line) for line in lines]


def test_a_crash_in_flight_lands_the_other_vehicles(tmp_path: Path) -> None:
    """The fleet core's fault policy on real vehicles: A1 is sent into the pillar while A2
    flies to the far goal T1 (about 6 m: the crash is seen long before A2 could get there)."""
    mission = load_mission(DATA / "fly_2v3g.toml")
    geo = mission.world.geo_origin
    events: list[ev.Event] = []
    bus = ev.EventBus()
    bus.subscribe(events.append)
    core = FleetCore(mission, bus)
    core.set_plan(plan_mission(mission))
    a1 = core.runs["A1"]
    assert a1.goal is not None
    a1.mission = mission_from_items("A1", a1.goal.id, tuple(_into_pillar(mission)), geo, 0.0)
    a2 = core.runs["A2"]
    far = plan_mission(mission, agent_ids=["A2"], goal_ids=["T1"]).paths["A2"]
    a2.goal = next(g for g in mission.goals if g.id == "T1")
    a2.mission = build_vehicle_mission(
        far, a2.agent.start_m, a2.goal.position_m, mission.flight, geo
    )
    with Fleet(mission.path, speed=5, log_dir=tmp_path) as fleet:
        try:
            core.connect([v.pymavlink_url for v in fleet.vehicles], 60.0)
            core.upload()
            core.go()
            success, reason = core.fly_until_done(60.0)
        finally:
            core.close()
    assert not success and reason == "vehicle(s) A1 crashed or were lost"
    assert core.runs["A1"].crashed
    assert a2.landed and not a2.goal_reached and not a2.crashed
    lands = [
        (e.agent, e.ok) for e in events if isinstance(e, ev.CommandResult) and e.action == "land"
    ]
    assert lands == [("A2", True)]


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--speed", "nan"], "--speed must be a finite number > 0"),
        (["--connect-timeout", "-5"], "--connect-timeout must be a finite number > 0"),
        (["--timeout", "inf"], "--timeout must be a finite number > 0"),
        (["--port-offset", "60000"], "--port-offset must be in 0..50700"),
        (["--port-offset", "next"], "--port-offset: not auto or a whole number: 'next'"),
    ],
)
def test_bad_numeric_options_exit_2_before_anything_starts(
    tmp_path: Path, args: list[str], words: str
) -> None:
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "gcs",
            "fly",
            str(ROOT / "missions" / "paper_4uav.toml"),
            *args,
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=60,
    )
    assert r.returncode == 2 and words in r.stderr and "Traceback" not in r.stderr
    assert list(tmp_path.iterdir()) == []  # no run folder, no simulator started


@pytest.mark.parametrize("how", ["locked", "bound"])
def test_a_taken_port_offset_exits_2_before_anything_starts(tmp_path: Path, how: str) -> None:
    """--port-offset K whose block another simulator holds (locked), or whose ground-station
    port another program has bound: one line, exit 2, no run folder."""
    held = reserve_block(2)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        if how == "bound":
            sock.bind(("127.0.0.1", held.gcs_port))
            held.release()  # unlocked: only the bound port is in the way
        try:
            r = subprocess.run(
                [sys.executable, "-m", "gcs", "fly", str(DATA / "fly_2v2g.toml"),
                 "--port-offset", str(held.offset)],
                capture_output=True, text=True, cwd=tmp_path, timeout=60,
            )  # fmt: skip
        finally:
            held.release()
    assert_no_traceback(r)
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip() == (
        f"gcs: error: --port-offset {held.offset}: the simulator's UDP ports are in use or "
        "locked by another simulator; use another offset, or auto"
    )
    assert list(tmp_path.iterdir()) == []
