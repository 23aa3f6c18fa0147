"""SIGTERM and SIGHUP to a real ``gcs fly`` in flight do what Ctrl-C does (hold, land, every
output written, exit 1), and its embedded simulator is gone afterwards: no process of its
group left, its port block unlocked (issue 16, section 2)."""

from __future__ import annotations

import signal
from pathlib import Path

import pytest
from fly_support import DATA, load_run, read_state, wait_for
from lifecycle_support import all_airborne, lock_holders, sim_group, start_fly, stop

from sitl_sim.process.procgroup import group_pids

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP], ids=["SIGTERM", "SIGHUP"])
def test_signal_in_flight_lands_writes_every_output_and_leaves_nothing(
    tmp_path: Path, sig: signal.Signals
) -> None:
    out = tmp_path / "run"
    proc = start_fly(DATA / "fly_2v3g.toml", out, "--speed", "1")
    try:
        wait_for(lambda: all_airborne(out), 150.0, "every vehicle in the air")
        sim_pid, before = sim_group(out)
        assert sim_pid in before and len(before) >= 2, before  # supervisor and its worker(s)
        offset = read_state(out)["options"]["port_offset"]
        assert sim_pid in lock_holders(offset, 2)
        proc.send_signal(sig)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        stop(proc)
    assert "Traceback" not in stderr, stderr
    assert proc.returncode == 1, (proc.returncode, stderr[-2000:])  # as after Ctrl-C
    run = load_run(out)
    assert run["report"]["reason"] == "interrupted by the operator", run["report"]["reason"]
    actions = [(e["action"], e["ok"]) for e in run["events"] if e["event"] == "command_result"]
    assert actions.index(("hold", True)) < actions.index(("land", True)), actions
    for v in run["report"]["vehicles"]:
        assert v["landed"] and not v["goal_reached"], v
    assert (out / "report.png").exists() and len(list(out.glob("*.tlog"))) == 2
    assert read_state(out)["stage"] == "ended"
    wait_for(lambda: not group_pids(sim_pid), 20.0, "no simulator process left")
    assert not lock_holders(offset, 2, out), "the simulator's port block is released"
    if sig == signal.SIGTERM:
        assert f"report: {out / 'report.json'}" in stdout


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_while_the_simulator_comes_up_is_honoured_at_once(
    tmp_path: Path, sig: signal.Signals
) -> None:
    """Interrupted while it waits for its embedded simulator's vehicles: it stops waiting at
    once, stops the simulator it started and ends the run (stage ended, no vehicles: no
    report)."""
    out = tmp_path / "run"
    proc = start_fly(DATA / "fly_2v3g.toml", out, "--speed", "1")
    try:
        wait_for(
            lambda: read_state(out).get("stage") == "connect" and read_state(out).get("sim"),
            120.0, "the simulator started",
        )  # fmt: skip
        sim_pid, _ = sim_group(out)
        proc.send_signal(sig)
        _, stderr = proc.communicate(timeout=60)  # not the 180 s wait for the vehicles
    finally:
        stop(proc)
    assert "Traceback" not in stderr, stderr
    assert proc.returncode == 1, (proc.returncode, stderr[-2000:])
    assert read_state(out)["stage"] == "ended"
    wait_for(lambda: not group_pids(sim_pid), 20.0, "no simulator process left")


def test_closed_terminal_lands_and_writes_every_output(tmp_path: Path) -> None:
    """gcs fly on a terminal that goes away (its window closed: the terminal hangs up, then
    SIGHUP): writing progress to the dead terminal must not stop the landing."""
    import os
    import pty
    import subprocess
    import sys
    import threading

    from fly_support import ROOT

    out = tmp_path / "run"
    master, slave = pty.openpty()
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs", "fly", str(DATA / "fly_2v3g.toml"), "--speed", "1",
         "--out", str(out)],
        stdin=slave, stdout=slave, stderr=slave, cwd=ROOT, start_new_session=True,
    )  # fmt: skip
    os.close(slave)

    def drain() -> None:
        while True:
            try:
                if not os.read(master, 65536):
                    return
            except OSError:
                return

    threading.Thread(target=drain, daemon=True).start()
    try:
        wait_for(lambda: all_airborne(out), 150.0, "every vehicle in the air")
        sim_pid, _ = sim_group(out)
        os.close(master)  # the terminal hangs up: every write to it fails from now on
        proc.send_signal(signal.SIGHUP)
        code = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert code == 1, code
    run = load_run(out)
    assert run["report"]["reason"] == "interrupted by the operator"
    assert all(v["landed"] for v in run["report"]["vehicles"]), run["report"]
    wait_for(lambda: not group_pids(sim_pid), 20.0, "no simulator process left")
