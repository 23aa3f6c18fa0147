"""A ground station killed in flight (SIGKILL) is resumed with ``gcs fly --resume``: the
simulator it started outlives it, the new process adopts it, checks the missions on board
and flies on; the run folder ends complete, with nothing recorded before lost. (Faults of
the resume itself: test_fly_resume_faults.py.)"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from fly_support import (
    DATA,
    assert_no_traceback,
    block_locked,
    gcs,
    read_state,
    reaped,
    tlog_messages,
    wait_for,
)

from sitl_sim.process.procgroup import pid_alive

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes


def _flown_m(data: bytes, started_unix_s: float | None, scratch: Path) -> float:
    """Length flown since the start in some .tlog bytes (whole records)."""
    from gcs.link.tlog import read_track
    from gcs.mission.spec import load_mission
    from gcs.report.flight import FlownTrack

    if started_unix_s is None:
        return 0.0
    scratch.write_bytes(data)
    geo = load_mission(DATA / "fly_2v2g.toml").world.geo_origin
    since = started_unix_s - (time.time() - time.monotonic())
    return FlownTrack.of("x", read_track(scratch, geo), since).length_m


def _well_under_way(out: Path, scratch: Path) -> bool:
    """Every vehicle airborne, short of its goal, and 0.5 m flown (its .tlog so far)."""
    runs = read_state(out).get("runs", {})
    if not runs or not all(r["airborne"] and not r["goal_reached"] for r in runs.values()):
        return False
    return all(
        _flown_m((out / f"{a}_sys{r['sysid']}.tlog").read_bytes(), r["started_unix_s"],
                 scratch) > 0.5
        for a, r in runs.items()
    )  # fmt: skip


def test_gcs_killed_in_flight_is_resumed_and_the_flight_completes(tmp_path: Path) -> None:
    """Signed with a key file typed relative to another directory; resumed from the repo
    with the key moved (given again: used); the report's tracks hold the flight before the
    kill too."""
    from gcs.mission.spec import load_mission

    mission = load_mission(DATA / "fly_2v2g.toml")
    (tmp_path / "fleet.key").write_text("the fleet's passphrase\n")
    out = tmp_path / "run"
    args = [sys.executable, "-m", "gcs", "fly", str(mission.path), "--speed", "0.5",
            "--out", str(out), "--signing-key-file", "fleet.key"]  # fmt: skip
    first = subprocess.Popen(args, cwd=tmp_path, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        wait_for(lambda: _well_under_way(out, tmp_path / "scratch.tlog"), 120.0)
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait()
    state = read_state(out)
    sim_pid = state["sim"]["pid"]
    with reaped(sim_pid):
        assert pid_alive(sim_pid), "the simulator must outlive the killed ground station"
        assert state["options"]["signing_key_file"] == str(tmp_path / "fleet.key")
        k = state["options"]["port_offset"]
        assert k != 0 and block_locked(k), "the simulator keeps its port block locked"
        journal_before = (out / "events.jsonl").read_text()
        tlog_sizes = {p.name: p.stat().st_size for p in out.glob("*.tlog")}
        tlog_of = {aid: out / f"{aid}_sys{r['sysid']}.tlog" for aid, r in state["runs"].items()}
        started = {aid: r["started_unix_s"] for aid, r in state["runs"].items()}
        assert not (out / "report.json").exists()
        (tmp_path / "fleet.key").rename(tmp_path / "moved.key")
        proc = gcs("fly", "--resume", str(out), "--json",
                   "--signing-key-file", str(tmp_path / "moved.key"), timeout_s=180.0)  # fmt: skip
        if proc.returncode == 0:  # it stops the simulator it adopted (before reaped() would)
            wait_for(lambda: not pid_alive(sim_pid), 15.0, "the adopted simulator stopped")
    assert_no_traceback(proc)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout)
    assert all(v["goal_reached"] and v["landed"] for v in report["vehicles"]), report
    for v in report["vehicles"]:  # the report's track: before the kill and after it
        aid = v["agent"]
        data = tlog_of[aid].read_bytes()
        size = tlog_sizes[tlog_of[aid].name]
        before_m = _flown_m(data[:size], started[aid], tmp_path / "scratch.tlog")
        after_m = _flown_m(data[size:], started[aid], tmp_path / "scratch.tlog")
        assert before_m > 0.5 and after_m > 0.5, (aid, before_m, after_m)
        assert v["flown_length_m"] >= before_m + after_m - 0.01, (v, before_m, after_m)
    assert (out / "events.jsonl").read_text().startswith(journal_before)
    assert "matches the run" in proc.stderr
    assert f"adopted sitl-sim (pid {sim_pid}, port offset {k})" in proc.stderr
    for name, size in tlog_sizes.items():
        assert (out / name).stat().st_size > size
        assert len(tlog_messages(out / name)) > 0
    assert (out / "report.png").stat().st_size > 0
    assert read_state(out)["stage"] == "ended"
    again = gcs("fly", "--resume", str(out))
    assert again.returncode == 2 and "nothing to resume" in again.stderr
    assert os.path.exists(out / "plan.json")


def test_resume_refuses_vehicles_that_hold_another_mission(tmp_path: Path) -> None:
    """A checkpoint says the vehicles fly the plan, but they hold no mission: clear error,
    exit 1, nothing uploaded behind the operator's back."""
    from gcs.core.events import EventBus
    from gcs.core.flight import Flight, FlyOptions
    from gcs.mission.spec import load_mission
    from gcs.planning.plan import plan_mission
    from sitl_sim import Fleet

    mission = load_mission(DATA / "fly_2v2g.toml")
    out = tmp_path / "run"
    with Fleet(mission.path, speed=5, log_dir=tmp_path / "sim") as fleet:
        flight = Flight(mission, FlyOptions(out=out, connect="given"), EventBus())
        flight.core.set_plan(plan_mission(mission))
        flight.urls, flight.stage = [v.pymavlink_url for v in fleet.vehicles], "fly"
        flight.checkpoint()
        proc = gcs("fly", "--resume", str(out), "--connect-timeout", "60", timeout_s=120.0)
    assert_no_traceback(proc)
    assert proc.returncode == 1, proc.stderr
    m1 = flight.core.runs["A1"].mission
    assert m1 is not None
    n = len(m1.items)
    want = f"A1 (system id 1) holds another mission than this run recorded (0 items, not {n})"
    assert want in proc.stderr
    assert "not resuming" in proc.stderr
