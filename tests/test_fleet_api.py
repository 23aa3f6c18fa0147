"""sitl_sim.Fleet and sitl_sim.process.ports on real sitl-sim processes over loopback UDP."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from fly_support import block_locked
from pymavlink import mavutil

import sitl_sim
from sitl_sim.errors import ConfigError, SimError
from sitl_sim.process.ports import PortsUnavailable, lock_dir, reserve_block, try_block
from sitl_sim.process.procgroup import group_pids

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "missions" / "paper_4uav.toml"


def live(pid: int) -> bool:
    """True if ``pid`` runs (a zombie waiting for PID 1 to reap it does not count)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat").read_text()
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def assert_nothing_left(pids: list[int], pgid: int) -> None:
    assert len(pids) >= 2  # the supervisor and at least one worker were seen
    assert [p for p in pids if live(p)] == []
    assert group_pids(pgid) == []


# -- ports ----------------------------------------------------------------------------------


def test_port_blocks_skip_locked_and_bound_ports_and_never_pick_px4s() -> None:
    first = reserve_block(4)
    assert first.offset != 0 and first.offset % 100 == 0
    assert (lock_dir() / f"{first.offset}.lock").exists()
    # another process cannot take a locked block; this one gets the next free block
    code = (
        "import sys; from sitl_sim.process.ports import try_block; "
        f"sys.exit(0 if try_block({first.offset}, 4) is None else 1)"
    )
    assert subprocess.run([sys.executable, "-c", code], timeout=30).returncode == 0
    # a port bound by someone else (PX4 SITL, a client) makes its block unusable. The
    # blocked block is one this test reserved first, so no other test's fleet binds it.
    target = reserve_block(4, start=first.offset + 100)
    blocker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    blocker.bind(("0.0.0.0", target.gcs_port))
    target.release()
    try:
        assert not block_locked(target.offset)  # so only the bound port keeps it from being taken
        assert try_block(target.offset, 4) is None
        second = reserve_block(4, start=first.offset)
        assert second.offset not in (first.offset, target.offset, 0)
        with pytest.raises(PortsUnavailable):
            reserve_block(4, offset=target.offset)
    finally:
        blocker.close()
        first.release()
    assert not block_locked(first.offset)  # released
    second.release()
    assert first.api_port(1) == 14541 + first.offset
    assert first.listen_port(3) == 14583 + first.offset
    assert first.gcs_port == 14550 + first.offset


def test_a_given_offset_leaves_the_api_ports_to_the_callers_clients() -> None:
    block = reserve_block(2)
    k = block.offset
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.bind(("127.0.0.1", 14541 + k))  # a client already listening for vehicle 2
    block.release()  # the fleet locks it itself
    try:
        with sitl_sim.Fleet(vehicles=2, speed=5, port_offset=k, wait_armable=False) as fleet:
            assert fleet.port_offset == k
            client.settimeout(5.0)
            data, _ = client.recvfrom(65535)  # vehicle 2's stream reaches the client
            assert data[5] == 2  # MAVLink 2 header: system id
            with pytest.raises(PortsUnavailable):
                sitl_sim.Fleet(vehicles=2, port_offset=k).start()  # locked by the first
    finally:
        client.close()


def test_big_fleets_lock_every_step_their_ports_span() -> None:
    block = reserve_block(80)  # ports 14540 + K .. 14659 + K: two steps
    try:
        assert len(block.lock_fds) == 2
        assert try_block(block.offset + 100, 1) is None
    finally:
        block.release()


# -- the fleet ------------------------------------------------------------------------------
def test_import_sitl_sim_stays_light() -> None:
    code = (
        "import sys, sitl_sim; sitl_sim.__doc__; "
        "heavy = {'numpy', 'casadi', 'pymavlink', 'pytest'} & set(sys.modules); "
        "sys.exit(1 if heavy else 0)"
    )
    assert subprocess.run([sys.executable, "-c", code], timeout=30).returncode == 0


def test_bad_arguments_are_refused_before_anything_starts(tmp_path: Path) -> None:
    with pytest.raises(ConfigError):
        sitl_sim.Fleet()
    with pytest.raises(ConfigError):
        sitl_sim.Fleet(mission=PAPER, vehicles=2)
    with pytest.raises(ConfigError):
        sitl_sim.Fleet(vehicles=0)
    with pytest.raises(ConfigError):
        sitl_sim.Fleet(vehicles=2, start_m=[(0, 0, 0)])
    with pytest.raises(ConfigError):
        sitl_sim.Fleet(vehicles=1, extra_args=["--port-offset", "5"])
    with pytest.raises(ConfigError):
        sitl_sim.Fleet(vehicles=1, extra_args=["--no-such-flag"])
    with pytest.raises(ConfigError):
        sitl_sim.Fleet(mission=tmp_path / "missing.toml")


def test_fleet_of_a_mission_exposes_vehicles_truth_and_logs(tmp_path: Path) -> None:
    with sitl_sim.Fleet(mission=PAPER, speed=10, seed=1, log_dir=tmp_path) as fleet:
        assert [v.sysid for v in fleet.vehicles] == [1, 2, 3, 4]
        k = fleet.port_offset
        assert k != 0
        v2 = fleet.vehicle(2)
        assert v2.connection_url == f"udpin://127.0.0.1:{14541 + k}"
        assert v2.pymavlink_url == f"udpin:127.0.0.1:{14541 + k}"
        assert v2.gcs_url == f"udpin://127.0.0.1:{14550 + k}"
        for v in fleet.vehicles:
            state = v.fresh_truth()
            assert state.position_world_m == pytest.approx(v.start_m, abs=1e-3)
            east, north, up = v.start_m
            assert v.position_ned_m == pytest.approx((north, east, -up), abs=1e-3)
            assert (v.armed, v.crashed, v.in_air, v.mode) == (False, False, False, "AUTO.LOITER")
        pids = fleet.started_pids()
        pgid = fleet.pid
        assert pgid is not None
    assert fleet.tlog_paths == [tmp_path / f"vehicle-{i}.tlog" for i in (1, 2, 3, 4)]
    assert all(p.stat().st_size > 0 for p in fleet.tlog_paths)
    assert all(p.is_file() for p in fleet.log_paths)
    assert_nothing_left(pids, pgid)
    assert try_block(k, 4) is not None  # the ports are free again


def test_truth_follows_what_a_client_commands_and_the_fleet_stops_when_the_test_fails() -> None:
    pids: list[int] = []
    fleet = sitl_sim.Fleet(vehicles=2, start_m=[(0, 0, 0), (3, 1, 0)], speed=10)
    with pytest.raises(RuntimeError, match="the test failed"), fleet:
        pgid = fleet.pid
        assert pgid is not None
        pids = fleet.started_pids()
        v2 = fleet.vehicles[1]
        link = mavutil.mavlink_connection(v2.pymavlink_url, source_system=255)
        link.wait_heartbeat(timeout=10)
        assert link.target_system == 2
        link.arducopter_arm()
        nan = float("nan")
        link.mav.command_long_send(2, 1, 22, 0, 0, 0, 0, nan, nan, nan, nan)  # take-off
        v2.wait_for(lambda s: s.armed and s.position_world_m[2] > 1.0, 20, "take-off")
        assert v2.mode in ("AUTO.TAKEOFF", "AUTO.LOITER") and v2.in_air
        assert fleet.vehicles[0].armed is False  # the other vehicle did not move
        assert fleet.vehicles[0].position_world_m == pytest.approx((0, 0, 0), abs=1e-3)
        link.close()
        raise RuntimeError("the test failed")
    assert_nothing_left(pids, pgid)


def test_a_killed_test_process_leaves_no_simulator(tmp_path: Path) -> None:
    """PR_SET_PDEATHSIG: the simulator stops when the process that started it is killed."""
    code = (
        "import sitl_sim, sys, time\n"
        "fleet = sitl_sim.Fleet(vehicles=1, speed=5, wait_armable=False).start()\n"
        "print(fleet.pid, flush=True)\n"
        "time.sleep(120)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        pgid = int(proc.stdout.readline())
        assert group_pids(pgid)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        deadline = time.monotonic() + 15
        while group_pids(pgid) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert group_pids(pgid) == []
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_a_fleet_started_in_a_thread_outlives_the_thread() -> None:
    fleets: list[sitl_sim.Fleet] = []
    thread = threading.Thread(
        target=lambda: fleets.append(sitl_sim.Fleet(vehicles=1, wait_armable=False).start())
    )
    thread.start()
    thread.join()
    fleet = fleets[0]
    try:  # it goes on simulating after the thread that started it ended
        fleet.vehicles[0].wait_for(lambda s: s.t_s > 0.5, 30.0, "0.5 s simulated")
        assert fleet.alive()
        assert fleet.vehicles[0].fresh_truth().t_s > 0.5
    finally:
        fleet.stop()
    assert fleet.process_ids() == []


def test_inject_signs_its_command_when_the_fleet_uses_signing(tmp_path: Path) -> None:
    key_file = tmp_path / "fleet.key"
    key_file.write_text("a passphrase\n")
    args = ["--signing-key-file", str(key_file)]
    with sitl_sim.Fleet(vehicles=1, speed=10, extra_args=args, log_dir=tmp_path) as fleet:
        fleet.inject(1, "motor")  # unsigned, it would be dropped: no answer, SimError
        unsigned = mavutil.mavlink_connection(fleet.vehicles[0].udpout_url, source_system=250)
        unsigned.mav.command_long_send(1, 1, 420, 0, 101, 0, 0, 0, 0, 0, 0)  # motor "ok"
        unsigned.close()
        t_s = fleet.vehicles[0].fresh_truth().t_s  # 1 s simulated: the unsigned one was read
        fleet.vehicles[0].wait_for(lambda s: s.t_s > t_s + 1.0, 30.0, "1 s simulated")
    log = (tmp_path / "vehicle-1.log").read_text()
    assert log.count('"event": "failure"') == 1  # the signed command only
    assert "a passphrase" not in log


def test_inject_reports_what_the_vehicle_answers() -> None:
    with sitl_sim.Fleet(vehicles=1, speed=10, allow_failure_injection=False) as fleet:
        with pytest.raises(SimError):
            fleet.inject(1, "motor")  # SYS_FAILURE_EN = 0: refused, as PX4 does
        with pytest.raises(SimError, match="unknown failure"):
            fleet.inject(1, "warp_drive")
        with pytest.raises(SimError, match="no vehicle"):
            fleet.inject(7, "motor")


def test_injected_link_loss_and_motor_failure() -> None:
    with sitl_sim.Fleet(vehicles=1, speed=10) as fleet:
        v = fleet.vehicles[0]
        link = mavutil.mavlink_connection(v.pymavlink_url, source_system=255)
        try:
            link.wait_heartbeat(timeout=10)
            link.arducopter_arm()
            nan = float("nan")
            link.mav.command_long_send(1, 1, 22, 0, 0, 0, 0, nan, nan, nan, nan)  # take-off
            v.wait_for(lambda s: s.position_world_m[2] > 1.0, 20, "take-off")
            fleet.inject(1, "link_lost")
            t_s = v.fresh_truth().t_s  # 1 s simulated: what was sent before has arrived
            v.wait_for(lambda s: s.t_s > t_s + 1.0, 30.0, "1 s simulated")
            while link.recv_msg() is not None:  # what was sent before the failure
                pass
            assert link.recv_match(blocking=True, timeout=1.5) is None  # silent
            assert v.fresh_truth().in_air  # the ground truth does not use the MAVLink link
            fleet.inject(1, "link_lost", "ok")
            assert link.recv_match(type="HEARTBEAT", blocking=True, timeout=3) is not None
            fleet.inject(1, "motor")
            crashed = v.wait_for(lambda s: s.crashed, 20, "the fall")
            assert crashed.position_world_m[2] < 0.1 and not crashed.armed
        finally:
            link.close()


# -- the pytest plugin in this project's own run ---------------------------------------------
@pytest.mark.sitl(speed=4, wait_armable=False)
@pytest.mark.parametrize(
    "sitl_fleet",
    [{"vehicles": 2, "start_m": [(0, 0, 0), (1, 2, 0)]}, {"mission": "missions/paper_4uav.toml"}],
    indirect=True,
    ids=["vehicles", "mission-relative-to-rootdir"],
)
def test_marker_and_indirect_parameters_configure_the_fixture(
    sitl_fleet: sitl_sim.Fleet, sitl_vehicle: sitl_sim.FleetVehicle
) -> None:
    assert sitl_fleet.speed == 4 and sitl_fleet.wait_armable is False
    assert sitl_vehicle is sitl_fleet.vehicles[0]
    if sitl_fleet.mission is None:
        assert sitl_fleet.vehicles[1].fresh_truth().position_world_m == pytest.approx((1, 2, 0))
    else:
        assert sitl_fleet.mission == PAPER
        assert len(sitl_fleet.vehicles) == 4
    assert sitl_fleet.log_dir is not None and sitl_fleet.log_dir.name == "sitl"  # in tmp_path
