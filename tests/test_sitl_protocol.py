"""pymavlink against real sitl-sim processes: mission protocol edge cases, failsafes,
target_system filtering, parameters, time sync, crashes."""

from __future__ import annotations

import itertools
import json
import math
import os
import signal
import struct
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from gcs.frames import GeoOrigin, degE7
from gcs.mission.spec import DEFAULT_ORIGIN_LLA
from sitl_sim import Fleet

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

ORIGIN = GeoOrigin(*DEFAULT_ORIGIN_LLA)
MISSION_ACCEPTED, UNSUPPORTED_FRAME, UNSUPPORTED, INVALID_SEQUENCE, CANCELLED = 0, 2, 3, 13, 15
OFFBOARD_MODE = 6 << 16
HOLD_MODE = (4 << 16) | (3 << 24)
POSITION_MASK = 0x09F8


class Client:
    """A pymavlink ground station talking to one vehicle's API port."""

    def __init__(self, sim: Fleet, index: int) -> None:
        self.sysid = sim.vehicles[index].sysid
        self.conn: Any = mavutil.mavlink_connection(
            sim.vehicles[index].pymavlink_url, source_system=250, source_component=190
        )
        # always MAVLink 2 out (mavutil may default to 1, which drops mission_type)
        self.mav = mavlink2.MAVLink(self.conn, srcSystem=250, srcComponent=190)
        assert self.conn.wait_heartbeat(timeout=10) is not None

    def recv(
        self,
        kind: str | list[str],
        timeout_s: float = 3.0,
        cond: Callable[[Any], bool] | None = None,
    ) -> Any:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            msg = self.conn.recv_match(type=kind, blocking=True, timeout=0.1)
            if (
                msg is not None
                and msg.get_srcSystem() == self.sysid
                and (cond is None or cond(msg))
            ):
                return msg
        return None

    def command(self, cmd: int, *params: float, target: int | None = None) -> Any:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        tgt = self.sysid if target is None else target
        self.mav.command_long_send(tgt, 1, cmd, 0, *p)
        return self.recv("COMMAND_ACK", 2.0, lambda m: m.command == cmd)

    def item(
        self, seq: int, point: tuple[float, float, float], command: int = 16, frame: int = 6
    ) -> None:
        lat, lon, _ = ORIGIN.world_to_global(point)
        self.mav.mission_item_int_send(
            self.sysid,
            1,
            seq,
            frame,
            command,
            0,
            1,
            0,
            0,
            0,
            math.nan,
            degE7(lat),
            degE7(lon),
            point[2],
            0,
        )

    def upload(self, points: list[tuple[float, float, float]]) -> int:
        self.mav.mission_count_send(self.sysid, 1, len(points), 0)
        while True:
            msg = self.recv(["MISSION_REQUEST_INT", "MISSION_ACK"], 3.0)
            assert msg is not None, "upload stalled"
            if msg.get_type() == "MISSION_ACK":
                return int(msg.type)
            self.item(msg.seq, points[msg.seq], 22 if msg.seq == 0 else 16)

    def download(self) -> list[Any]:
        self.mav.mission_request_list_send(self.sysid, 1, 0)
        count = self.recv("MISSION_COUNT")
        assert count is not None
        items = []
        for seq in range(count.count):
            self.mav.mission_request_int_send(self.sysid, 1, seq, 0)
            item = self.recv("MISSION_ITEM_INT", cond=lambda m, s=seq: m.seq == s)
            assert item is not None
            items.append(item)
        self.mav.mission_ack_send(self.sysid, 1, 0, 0)
        return items

    def heartbeat(self) -> Any:
        return self.recv("HEARTBEAT")

    def close(self) -> None:
        self.conn.close()


@pytest.fixture(scope="module")
def sim() -> Iterator[Fleet]:
    with Fleet(vehicles=3, speed=10) as fleet:
        yield fleet
    assert fleet.process_ids() == []


@pytest.fixture
def v1(sim: Fleet) -> Iterator[Client]:
    client = Client(sim, 0)
    yield client
    client.close()


PLAN = [(0.0, 0.0, 2.0), (2.0, 0.0, 2.0), (2.0, 2.0, 2.0)]


def test_stalled_upload_is_cancelled_and_old_mission_stays(v1: Client) -> None:
    assert v1.upload(PLAN) == MISSION_ACCEPTED
    v1.mav.mission_count_send(v1.sysid, 1, 5, 0)
    first = v1.recv("MISSION_REQUEST_INT", cond=lambda m: m.seq == 0)
    assert first is not None
    v1.item(0, PLAN[0], 22)
    assert v1.recv("MISSION_REQUEST_INT", cond=lambda m: m.seq == 1) is not None
    retries = 0
    deadline = time.monotonic() + 5.0
    ack = None
    while time.monotonic() < deadline and ack is None:  # stall: never answer again
        msg = v1.recv(["MISSION_REQUEST_INT", "MISSION_ACK"], 0.5)
        if msg is not None and msg.get_type() == "MISSION_REQUEST_INT":
            retries += 1
        elif msg is not None:
            ack = msg
    assert ack is not None and ack.type == CANCELLED
    assert retries == 5
    assert [(i.command, i.seq) for i in v1.download()] == [(22, 0), (16, 1), (16, 2)]


def test_out_of_range_sequence_numbers(v1: Client) -> None:
    v1.mav.mission_count_send(v1.sysid, 1, 2, 0)
    assert v1.recv("MISSION_REQUEST_INT") is not None
    v1.item(7, PLAN[0])
    ack = v1.recv("MISSION_ACK")
    assert ack is not None and ack.type == INVALID_SEQUENCE
    v1.mav.mission_request_int_send(v1.sysid, 1, 99, 0)
    ack = v1.recv("MISSION_ACK")
    assert ack is not None and ack.type == INVALID_SEQUENCE


@pytest.mark.parametrize(
    ("command", "frame", "result"),
    [(31000, 6, UNSUPPORTED), (16, 1, UNSUPPORTED_FRAME), (16, 10, UNSUPPORTED_FRAME)],
)
def test_bad_items_are_refused(v1: Client, command: int, frame: int, result: int) -> None:
    before = [(i.command, i.x, i.y) for i in v1.download()]
    v1.mav.mission_count_send(v1.sysid, 1, 2, 0)
    assert v1.recv("MISSION_REQUEST_INT") is not None
    v1.item(0, PLAN[0], command, frame)
    ack = v1.recv("MISSION_ACK")
    assert ack is not None and ack.type == result
    assert [(i.command, i.x, i.y) for i in v1.download()] == before


def test_unknown_command_is_unsupported(v1: Client) -> None:
    ack = v1.command(31010, 1.0)
    assert ack is not None and ack.result == 3  # MAV_RESULT_UNSUPPORTED


def test_deprecated_mission_item_and_request(v1: Client) -> None:
    v1.mav.mission_count_send(v1.sysid, 1, 2, 0)
    for seq in range(2):
        req = v1.recv("MISSION_REQUEST_INT", cond=lambda m, s=seq: m.seq == s)
        assert req is not None
        lat, lon, _ = ORIGIN.world_to_global(PLAN[seq])
        v1.mav.mission_item_send(v1.sysid, 1, seq, 3, 16, 0, 1, 0, 0, 0, 0, lat, lon, 2.0, 0)
    ack = v1.recv("MISSION_ACK")
    assert ack is not None and ack.type == MISSION_ACCEPTED
    v1.mav.mission_request_send(v1.sysid, 1, 1, 0)
    item = v1.recv("MISSION_ITEM_INT")
    assert item is not None and item.seq == 1
    lat, lon, _ = ORIGIN.world_to_global(PLAN[1])
    tol = 100  # degE7: MISSION_ITEM carries lat/lon as float32 (about 1e-5 deg at 65 N)
    assert abs(item.x - degE7(lat)) <= tol and abs(item.y - degE7(lon)) <= tol


def test_duplicates_do_not_break_an_upload(v1: Client) -> None:
    v1.mav.mission_count_send(v1.sysid, 1, 3, 0)
    v1.mav.mission_count_send(v1.sysid, 1, 3, 0)  # a re-sent count: not a restart
    ack = None
    sent: set[int] = set()
    while ack is None:
        msg = v1.recv(["MISSION_REQUEST_INT", "MISSION_ACK"], 3.0)
        assert msg is not None
        if msg.get_type() == "MISSION_ACK":
            ack = msg
            break
        if msg.seq in sent:
            continue
        sent.add(msg.seq)
        for _ in range(2):  # every item twice
            v1.item(msg.seq, PLAN[msg.seq])
    assert ack.type == MISSION_ACCEPTED
    v1.item(2, PLAN[2])  # the last item again, as if the final ACK had been lost
    again = v1.recv("MISSION_ACK")
    assert again is not None and again.type == MISSION_ACCEPTED
    assert len(v1.download()) == 3


def test_set_current_and_clear(v1: Client) -> None:
    assert v1.upload(PLAN) == MISSION_ACCEPTED
    v1.mav.mission_set_current_send(v1.sysid, 1, 2)
    assert v1.recv("MISSION_CURRENT", cond=lambda m: m.seq == 2) is not None
    ack = v1.command(224, 9.0)  # DO_SET_MISSION_CURRENT out of range
    assert ack is not None and ack.result == 2  # DENIED
    v1.mav.mission_clear_all_send(v1.sysid, 1, 0)
    ack = v1.recv("MISSION_ACK")
    assert ack is not None and ack.type == MISSION_ACCEPTED
    assert v1.download() == []


def test_target_system_filtering(sim: Fleet, v1: Client) -> None:
    assert v1.command(400, 1.0, target=7) is None  # addressed to system 7: ignored
    assert not v1.heartbeat().base_mode & 128
    ack = v1.command(511, 30, 100000, target=0)  # broadcast: answered
    assert ack is not None and ack.result == 0
    v2 = Client(sim, 1)
    try:
        v2.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)  # to sysid 1, on port 2
        assert v2.recv("COMMAND_ACK", 1.0) is None
        assert not v2.heartbeat().base_mode & 128
    finally:
        v2.close()


def test_fence_and_rally_are_separate_lists(v1: Client) -> None:
    assert v1.upload(PLAN) == MISSION_ACCEPTED
    lat, lon, _ = ORIGIN.world_to_global((5.0, 5.0, 0.0))
    for mtype, command in ((1, 5003), (2, 5100)):  # a fence circle, a rally point
        v1.mav.mission_count_send(v1.sysid, 1, 1, mtype)
        assert v1.recv("MISSION_REQUEST_INT", cond=lambda m, t=mtype: m.mission_type == t)
        v1.mav.mission_item_int_send(
            v1.sysid, 1, 0, 5, command, 0, 1, 3.0, 0, 0, 0, degE7(lat), degE7(lon), 0.0, mtype
        )
        ack = v1.recv("MISSION_ACK", cond=lambda m, t=mtype: m.mission_type == t)
        assert ack is not None and ack.type == MISSION_ACCEPTED
        v1.mav.mission_request_list_send(v1.sysid, 1, mtype)
        count = v1.recv("MISSION_COUNT", cond=lambda m, t=mtype: m.mission_type == t)
        assert count is not None and count.count == 1
    assert len(v1.download()) == 3  # the mission itself is untouched


def test_params_list_read_set(v1: Client) -> None:
    v1.mav.param_request_list_send(v1.sysid, 1)
    values: dict[str, Any] = {}
    while True:
        msg = v1.recv("PARAM_VALUE", 1.0)
        if msg is None:
            break
        values[msg.param_id] = msg
    count = next(iter(values.values())).param_count
    assert len(values) == count and sorted(m.param_index for m in values.values()) == list(
        range(count)
    )
    assert values["NAV_ACC_RAD"].param_value == pytest.approx(0.4)
    sysid_raw = values["MAV_SYS_ID"].param_value
    assert struct.unpack("<i", struct.pack("<f", sysid_raw))[0] == 1  # bytewise INT32
    assert {"MPC_XY_CRUISE", "NMPC_QX2", "NMPC_QDU1", "SIM_BODY_RAD"} <= set(values)
    v1.mav.param_set_send(v1.sysid, 1, b"MPC_XY_CRUISE", 2.0, 9)
    got = v1.recv("PARAM_VALUE", cond=lambda m: m.param_id == "MPC_XY_CRUISE")
    assert got is not None and got.param_value == pytest.approx(2.0)
    v1.mav.param_set_send(v1.sysid, 1, b"MPC_XY_CRUISE", 1e9, 9)  # out of range: refused
    got = v1.recv("PARAM_VALUE", cond=lambda m: m.param_id == "MPC_XY_CRUISE")
    assert got is not None and got.param_value == pytest.approx(2.0)
    v1.mav.param_request_read_send(v1.sysid, 1, b"NMPC_QX2", -1)
    got = v1.recv("PARAM_VALUE", cond=lambda m: m.param_id == "NMPC_QX2")
    assert got is not None and got.param_value == pytest.approx(40.0)


def test_timesync_and_ping(v1: Client) -> None:
    v1.mav.timesync_send(0, 123456789)
    ts = v1.recv("TIMESYNC", cond=lambda m: m.ts1 == 123456789)
    assert ts is not None and ts.tc1 > 0
    v1.mav.ping_send(42, 7, 0, 0)
    pong = v1.recv("PING", cond=lambda m: m.seq == 7)
    assert pong is not None and pong.target_system == 250 and pong.time_usec == 42


def _stream(client: Client, ned: tuple[float, float, float], seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        client.mav.set_position_target_local_ned_send(
            0, client.sysid, 1, 1, POSITION_MASK, *ned, 0, 0, 0, 0, 0, 0, 0, 0
        )
        client.conn.recv_match(blocking=True, timeout=0.05)


def _position_ned(client: Client) -> tuple[float, float, float]:
    msg = client.recv("LOCAL_POSITION_NED")
    assert msg is not None
    return (msg.x, msg.y, msg.z)


def test_offboard_rules_and_bad_setpoints(sim: Fleet) -> None:
    c = Client(sim, 2)  # vehicle 3 starts at (4, 0, 0): NED (0, 4, 0)
    try:
        ack = c.command(176, 1, 6, 0)
        assert ack is not None and ack.result == 1  # no stream: TEMPORARILY_REJECTED
        assert c.command(400, 1.0).result == 0
        assert c.command(22, 0, 0, 0, math.nan, math.nan, math.nan, ORIGIN.alt_m + 1.5).result == 0
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and _position_ned(c)[2] > -1.3:
            pass
        target = (1.0, 4.0, -1.5)
        _stream(c, target, 0.3)
        assert c.command(176, 1, 6, 0).result == 0
        _stream(c, target, 2.0)
        assert c.heartbeat().custom_mode == OFFBOARD_MODE
        assert math.dist(_position_ned(c), target) < 0.3
        for bad in [(math.nan, 4.0, -1.5), (1e6, 4.0, -1.5)]:
            c.mav.set_position_target_local_ned_send(
                0, c.sysid, 1, 1, POSITION_MASK, *bad, 0, 0, 0, 0, 0, 0, 0, 0
            )
        text = c.recv("STATUSTEXT", 2.0, lambda m: "refused" in m.text)
        assert text is not None
        # the stream stops (only bad setpoints arrived): hold after COM_OF_LOSS_T (1 s wall)
        hb = c.recv("HEARTBEAT", 3.0, lambda m: m.custom_mode == HOLD_MODE)
        assert hb is not None and hb.base_mode & 128
        time.sleep(0.5)
        assert math.dist(_position_ned(c), target) < 0.3  # kept hovering where it was
        lat, lon, alt = ORIGIN.world_to_global((4.5, 0.5, 1.2))  # DO_REPOSITION, as MAVSDK's goto
        assert c.command(192, -1, 0, 0, math.nan, lat, lon, alt).result == 0
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and math.dist(_position_ned(c), (0.5, 4.5, -1.2)) > 0.2:
            pass
        assert math.dist(_position_ned(c), (0.5, 4.5, -1.2)) <= 0.2
        assert c.command(20).result == 0  # RETURN_TO_LAUNCH: climb, fly home, land, disarm
        hb = c.recv("HEARTBEAT", 20.0, lambda m: not m.base_mode & 128)
        assert hb is not None
        north, east, down = _position_ned(c)
        assert math.hypot(north - 0.0, east - 4.0) < 0.2 and abs(down) < 0.05
        landed = c.recv("EXTENDED_SYS_STATE")
        assert landed is not None and landed.landed_state == 1  # MAV_LANDED_STATE_ON_GROUND
    finally:
        c.close()
    assert sim.alive()


CRASH_MISSION = """
name = "crash"
[world]
bounds_min_m = [-2.0, -2.0, 0.0]
bounds_max_m = [10.0, 10.0, 5.0]
resolution_m = 0.5
[[world.obstacles]]
kind = "box"
min_m = [3.0, -2.0, 0.0]
max_m = [4.0, 10.0, 5.0]
[[agents]]
id = "A1"
start_m = [0.0, 0.0, 0.0]
[[goals]]
id = "T1"
position_m = [6.0, 0.0, 1.0]
"""


def test_crash_into_a_wall(tmp_path: Path) -> None:
    mission = tmp_path / "crash.toml"
    mission.write_text(CRASH_MISSION)
    logs = tmp_path / "logs"
    with Fleet(mission, speed=10, log_dir=logs) as sim:
        c = Client(sim, 0)
        try:
            assert c.upload([(0.0, 0.0, 1.0), (6.0, 0.0, 1.0)]) == MISSION_ACCEPTED
            assert c.command(400, 1.0).result == 0
            assert c.command(300, 0.0).result == 0
            text = c.recv("STATUSTEXT", 15.0, lambda m: m.text.startswith("Crash"))
            assert text is not None and text.severity == 0
            hb = c.heartbeat()
            assert hb.system_status == 6 and not hb.base_mode & 128  # MAV_STATE_EMERGENCY
            east = _position_ned(c)[1]
            assert 2.5 < east < 3.0
            assert c.command(400, 1.0).result == 2  # a crashed vehicle cannot re-arm
        finally:
            c.close()
    lines = [json.loads(x) for x in (logs / "vehicle-1.log").read_text().splitlines()]
    assert any(x["event"] == "crash" for x in lines)
    assert (logs / "vehicle-1.tlog").stat().st_size > 0


def test_set_message_interval_and_autopilot_version(v1: Client) -> None:
    ack = v1.command(511, 30, 1_000_000)  # ATTITUDE at 1 Hz simulated
    assert ack is not None and ack.result == 0
    assert v1.recv("ATTITUDE", 5.0) is not None  # the phase of the new schedule
    stamps: list[int] = []
    for _ in range(4):
        msg = v1.recv("ATTITUDE", 5.0)
        assert msg is not None, f"ATTITUDE stopped after {stamps}"
        stamps.append(int(msg.time_boot_ms))
    # simulated time, whatever the machine's load: 1000 ms apart (the default is 50 ms)
    assert [b - a for a, b in itertools.pairwise(stamps)] == [1000] * 3, stamps
    assert v1.command(511, 30, 0).result == 0  # back to the default
    # GET_MESSAGE_INTERVAL of an id MESSAGE_INTERVAL's uint16 cannot hold: denied, answered
    assert v1.command(510, 70_000).result == 2
    assert v1.command(510, 30).result == 0
    answer = v1.recv("MESSAGE_INTERVAL", 5.0)
    assert answer is not None and answer.message_id == 30
    assert v1.command(512, 148).result == 0
    version = v1.recv("AUTOPILOT_VERSION")
    assert version is not None
    for bit in (4, 8, 16, 128, 8192):
        assert version.capabilities & bit


def _children(pid: int) -> list[int]:
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            kids.append(int(stat.parent.name))
    return kids


def test_dead_worker_is_reported(tmp_path: Path) -> None:
    err = tmp_path / "stderr.txt"
    sim = Fleet(
        vehicles=2, speed=5, extra_args=["--workers", "2"], wait_armable=False, output_path=err
    ).start()
    try:
        assert sim.pid is not None
        workers = [p for p in _children(sim.pid) if "spawn_main" in _cmdline(p)]
        assert len(workers) == 2
        os.kill(workers[0], signal.SIGKILL)
        assert sim.wait(10) == 1
        assert "died" in err.read_text()
    finally:
        sim.stop()
    assert not sim.process_ids()


def test_ctrl_c_stops_every_process() -> None:
    sim = Fleet(vehicles=3, speed=5, wait_armable=False).start()
    try:
        assert sim.pid is not None
        os.killpg(sim.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
        assert sim.wait(10) == 0
        deadline = time.monotonic() + 5
        while sim.process_ids() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not sim.process_ids()
    finally:
        sim.stop()


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""
