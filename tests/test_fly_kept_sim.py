"""The simulator ``gcs fly`` keeps for ``--resume`` after its ground station was killed: its
vehicles land on PX4's data-link-loss failsafe and it exits after the resume window,
releasing its ports; a resume after the vehicles finished on their own counts the goals
reached at once; a decoy pid in state.json is refused and never signalled (issue 16)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from fly_support import DATA, assert_no_traceback, gcs, read_state, reaped, wait_for
from lifecycle_support import all_airborne, lock_holders, start_fly, vehicle_log

from gcs.core.events import EventBus
from gcs.core.flight import Flight, FlyOptions
from gcs.mission.spec import load_mission
from gcs.planning.plan import plan_mission
from sitl_sim.process.procgroup import group_pids, pid_alive

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

FAILSAFE_TEXT = "Connection to ground station lost: failsafe AUTO.LAND"


def _under_way(out: Path) -> bool:
    """Flying, and no goal reached yet."""
    runs = read_state(out).get("runs", {})
    return any(r["airborne"] for r in runs.values()) and not any(
        r["goal_reached"] for r in runs.values()
    )


def _in_the_air(out: Path) -> bool:
    """Every vehicle took off and none landed yet (reached goals do not matter)."""
    runs = read_state(out).get("runs", {})
    return bool(runs) and all(r["airborne"] and not r["landed"] for r in runs.values())


def _hover_mission(tmp_path: Path) -> Path:
    """fly_2v2g with ``at_goal = "hover"``: a vehicle at its goal stays in the air until its
    ground station lands it, so both are in the air together for as long as a loaded machine
    needs to see it (A2 starts 2 s after A1, which reaches its goal 1.4 s later)."""
    text = (DATA / "fly_2v2g.toml").read_text()
    path = tmp_path / "fly_2v2g_hover.toml"
    path.write_text(text.replace("[flight]\n", '[flight]\nat_goal = "hover"\n', 1))
    return path


def _kill_in_flight(
    out: Path,
    speed: str,
    sim_args: str,
    when: Callable[[Path], bool] = all_airborne,
    mission: Path = DATA / "fly_2v2g.toml",
) -> tuple[int, int]:
    """Fly ``mission``, SIGKILL the ground station once ``when(out)`` (default: both vehicles
    in the air, short of their goals); returns the simulator's pid and port offset."""
    proc = start_fly(mission, out, "--speed", speed, sim_args=sim_args)
    try:
        wait_for(lambda: when(out), 150.0, "the flight under way")
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.communicate()
    state = read_state(out)
    return int(state["sim"]["pid"]), int(state["options"]["port_offset"])


def _events(out: Path, sysid: int, kind: str) -> list[dict[str, object]]:
    return [e for e in vehicle_log(out, sysid) if e["event"] == kind]


def test_killed_gcs_vehicles_land_on_datalink_loss_and_sim_exits_after_window(
    tmp_path: Path,
) -> None:
    out = tmp_path / "run"
    sim_pid, offset = _kill_in_flight(
        out, "2", "--param COM_DL_LOSS_T=5 --resume-window-s 14", _in_the_air,
        _hover_mission(tmp_path),
    )  # fmt: skip
    with reaped(sim_pid):
        assert group_pids(sim_pid) and sim_pid in lock_holders(offset, 2, out), "kept, locked"
        for sysid in (1, 2):  # both vehicles: failsafe, landed, disarmed, while it runs
            wait_for(
                lambda s=sysid: _events(out, s, "disarmed"),  # type: ignore[misc]
                40.0, f"vehicle {sysid} landed and disarmed",
            )  # fmt: skip
            texts = [e["text"] for e in _events(out, sysid, "statustext")]
            assert FAILSAFE_TEXT in texts, texts
            assert "Landing detected" in texts[texts.index(FAILSAFE_TEXT) :], texts
        assert group_pids(sim_pid), "the simulator waits out its resume window"
        wait_for(lambda: not group_pids(sim_pid), 40.0, "the simulator gone after its window")
        assert not lock_holders(offset, 2, out), "its port block is released"
        log = (out / "sim" / "sitl-sim.log").read_text()
        assert "(resume window): stopping" in log, log[-2000:]


def test_resume_after_the_vehicles_finished_counts_the_goals_reached(tmp_path: Path) -> None:
    """Killed in flight; the vehicles fly on (failsafe off) and land, disarmed, on their last
    item while no ground station runs; the resume finds them so and succeeds at once."""
    out = tmp_path / "run"
    sim_pid, _ = _kill_in_flight(out, "4", "--param NAV_DLL_ACT=0", _under_way)
    with reaped(sim_pid):
        for sysid in (1, 2):
            wait_for(
                lambda s=sysid: _events(out, s, "disarmed"),  # type: ignore[misc]
                120.0, f"vehicle {sysid} finished its mission",
            )  # fmt: skip
        assert not any(r["goal_reached"] for r in read_state(out)["runs"].values())
        # without recognising the finished missions it would run to this timeout: exit 1
        proc = gcs("fly", "--resume", str(out), "--json", "--timeout", "90", timeout_s=150.0)
    assert_no_traceback(proc)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout)
    assert all(v["goal_reached"] and v["landed"] for v in report["vehicles"]), report
    assert "while no ground station ran: the goal counts reached" in proc.stderr
    assert read_state(out)["stage"] == "ended"


def test_resume_refuses_a_decoy_pid_and_never_signals_it(tmp_path: Path) -> None:
    """state.json names a live process whose command line says sitl_sim but that does not
    hold the run's port lock: exit 2 naming the file and why; the decoy is left alone."""
    mission = load_mission(DATA / "fly_2v2g.toml")
    out = tmp_path / "run"
    marker = tmp_path / "signalled"
    decoy = subprocess.Popen(
        [sys.executable, "-c",
         "import pathlib, signal, sys, time\n"
         "def note(s, f): pathlib.Path(sys.argv[1]).write_text(str(s))\n"
         "for s in (signal.SIGINT, signal.SIGTERM): signal.signal(s, note)\n"
         "time.sleep(120)\n",
         str(marker), "sitl_sim", "--port-offset", "4200"],
    )  # fmt: skip
    try:
        flight = Flight(mission, FlyOptions(out=out, connect="udpin:127.0.0.1:9"), EventBus())
        flight.core.set_plan(plan_mission(mission))
        flight.urls, flight.stage = ["udpin:127.0.0.1:9"], "fly"
        flight.checkpoint()
        state = json.loads((out / "state.json").read_text())
        state["sim"] = {"pid": decoy.pid, "log": "sim/sitl-sim.log"}
        state["options"]["port_offset"] = 4200
        (out / "state.json").write_text(json.dumps(state))
        proc = gcs("fly", "--resume", str(out), "--connect-timeout", "5", timeout_s=60.0)
        assert_no_traceback(proc)
        assert proc.returncode == 2, proc.stderr
        (line,) = proc.stderr.strip().splitlines()
        assert str(out / "state.json") in line, line
        assert f"sim.pid {decoy.pid} is not this run's simulator" in line, line
        assert "does not hold the port lock" in line and "not signalled" in line, line
        assert pid_alive(decoy.pid) and not marker.exists(), "the decoy was signalled"
        decoy.kill()
        decoy.wait()  # gone, as a simulator after its resume window
        gone = gcs("fly", "--resume", str(out), "--connect-timeout", "5", timeout_s=60.0)
        assert gone.returncode == 2, gone.stderr
        assert f"(sim.pid {decoy.pid}) is not running any more" in gone.stderr, gone.stderr
    finally:
        decoy.kill()
        decoy.wait()
