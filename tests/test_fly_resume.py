"""A ground station killed in flight (SIGKILL) is resumed with ``gcs fly --resume``: the
simulator it started outlives it, the new process adopts it, checks the missions on board
and flies on; the run folder ends complete, with nothing recorded before lost."""

from __future__ import annotations

import fcntl
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from fly_support import DATA, ROOT, assert_no_traceback, gcs, tlog_messages

from sitl_sim.ports import lock_dir
from sitl_sim.procgroup import pid_alive


def _wait_for(cond: object, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():  # type: ignore[operator]
            return
        time.sleep(0.1)
    raise AssertionError("timed out waiting")


def _state(out: Path) -> dict[str, Any]:
    try:
        state: dict[str, Any] = json.loads((out / "state.json").read_text())
        return state
    except (OSError, ValueError):
        return {}


def _locked(offset: int) -> bool:
    """True if some process holds the lock of the port block at ``offset``."""
    fd = os.open(lock_dir() / f"{offset}.lock", os.O_RDWR)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False


def test_gcs_killed_in_flight_is_resumed_and_the_flight_completes(tmp_path: Path) -> None:
    out = tmp_path / "run"
    args = [sys.executable, "-m", "gcs.cli", "fly", str(DATA / "fly_2v2g.toml"), "--speed", "3",
            "--out", str(out)]  # fmt: skip
    first = subprocess.Popen(args, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_for(lambda: _state(out).get("stage") == "fly", 120.0)
        time.sleep(2.0)  # in the air
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait()
    state = _state(out)
    sim_pid = state["sim"]["pid"]
    assert pid_alive(sim_pid), "the simulator must outlive the killed ground station"
    k = state["options"]["port_offset"]
    assert k != 0 and _locked(k), "the simulator keeps its port block locked"
    journal_before = (out / "events.jsonl").read_text()
    tlog_sizes = {p.name: p.stat().st_size for p in out.glob("*.tlog")}
    assert not (out / "report.json").exists()
    proc = gcs("fly", "--resume", str(out), "--json", timeout_s=180.0)
    assert_no_traceback(proc)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout)
    assert all(v["goal_reached"] and v["landed"] for v in report["vehicles"]), report
    assert (out / "events.jsonl").read_text().startswith(journal_before)
    assert "matches the run" in proc.stderr
    assert f"adopted sitl-sim (pid {sim_pid}, port offset {k})" in proc.stderr
    for name, size in tlog_sizes.items():
        assert (out / name).stat().st_size > size
        assert len(tlog_messages(out / name)) > 0
    assert (out / "report.png").stat().st_size > 0
    assert _state(out)["stage"] == "ended"
    _wait_for(lambda: not pid_alive(sim_pid), 15.0)
    again = gcs("fly", "--resume", str(out))
    assert again.returncode == 2 and "nothing to resume" in again.stderr
    assert os.path.exists(out / "plan.json")


def test_resume_refuses_vehicles_that_hold_another_mission(tmp_path: Path) -> None:
    """A checkpoint says the vehicles fly the plan, but they hold no mission: clear error,
    exit 1, nothing uploaded behind the operator's back."""
    from gcs.core.events import EventBus
    from gcs.core.flight import Flight, FlyOptions
    from gcs.mission import load_mission
    from gcs.plan import plan_mission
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
