"""The link layer against a real sitl-sim: state, commands, missions, .tlog (loopback UDP)."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from fly_support import DATA, tlog_messages, wait_for
from pymavlink.dialects.v20 import common as mavlink2

from gcs.errors import CommandDenied, LinkError, MissionRejected
from gcs.frames import degE7
from gcs.link import Link, TlogWriter, commands
from gcs.link.mission_upload import download_mission, upload_all, upload_mission
from gcs.mission.items import MissionItem
from gcs.mission.spec import load_mission
from sitl_sim import Fleet
from sitl_sim.process.ports import reserve_block

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

MISSION = DATA / "fly_2v2g.toml"


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Where the link writes its .tlog files."""
    return tmp_path_factory.mktemp("link")


@pytest.fixture(scope="module")
def link(logs: Path) -> Iterator[Link]:
    """Two sitl-sim vehicles, and a link on their API ports with a .tlog each."""
    mission = load_mission(MISSION)
    with Fleet(MISSION, speed=10, log_dir=logs, wait_armable=False) as fleet:
        lk = Link(
            [v.pymavlink_url for v in fleet.vehicles],
            mission.world.geo_origin,
            tlog_factory=lambda sysid: TlogWriter(logs / f"sys{sysid}.tlog"),
        )
        lk.wait_for_vehicles([1, 2], 60.0)
        yield lk
        lk.close()


def _items(n: int, lat_offset_e7: int) -> list[MissionItem]:
    mission = load_mission(MISSION)
    lat, lon, alt = mission.world.geo_origin.world_to_global((-2.2, -2.6, 1.0))  # type: ignore[arg-type]
    return [
        MissionItem(k, 22 if k == 0 else 16, lat_e7=degE7(lat) + lat_offset_e7 + 50 * k,
                    lon_e7=degE7(lon), alt_m=alt + 0.1 * k, current=k == 0)
        for k in range(n)
    ]  # fmt: skip


def test_state_is_decoded_in_the_world_frame(link: Link) -> None:
    mission = load_mission(MISSION)
    wait_for(
        lambda: all(link.snapshot(s).p_world_m is not None and link.snapshot(s).heartbeats
                    and link.snapshot(s).mode.startswith("AUTO.") for s in (1, 2)),
        10.0, "both vehicles' state",
    )  # fmt: skip
    for sysid, agent in zip((1, 2), mission.agents, strict=True):
        snap = link.snapshot(sysid)
        assert snap.heartbeats >= 1 and snap.age_s() < 2.0
        assert snap.mode.startswith("AUTO.") and not snap.armed and not snap.crashed
        assert snap.on_ground and snap.p_world_m is not None
        assert max(abs(a - b) for a, b in zip(snap.p_world_m, agent.start_m, strict=True)) < 0.05


def test_concurrent_uploads_reach_the_right_vehicle(link: Link) -> None:
    one, two = _items(5, 0), _items(8, 100)  # both inside the world (its geofence)
    retries = upload_all(link, {1: one, 2: two})
    assert set(retries) == {1, 2}
    for sysid, sent in ((1, one), (2, two)):
        got = download_mission(link, sysid)
        assert len(got) == len(sent)
        assert all(a.same_content(b) for a, b in zip(got, sent, strict=True)), sysid


def test_rejected_mission_names_the_result(link: Link) -> None:
    bad = [MissionItem(0, 16, lat_e7=95 * 10**7, lon_e7=0, alt_m=10.0, current=True)]
    with pytest.raises(MissionRejected, match=r"system id 1 rejected the mission: MAV_MISSION_"):
        upload_mission(link, 1, bad)


def test_a_refused_count_fails_at_once_not_after_the_retries(link: Link) -> None:
    """A vehicle that refuses MISSION_COUNT itself (1001 items: NO_SPACE) answers before any
    item is requested; that ACK is this transfer's, not a stale one to wait out (~36 s)."""
    t0 = time.monotonic()
    with pytest.raises(MissionRejected, match=r"rejected the mission: MAV_MISSION_NO_SPACE"):
        upload_mission(link, 1, _items(1001, 0))
    assert time.monotonic() - t0 < 10.0  # the retries would take 6 x 1.5 s x 4 restarts


def test_denied_and_unsupported_commands_are_not_no_answer(link: Link) -> None:
    with pytest.raises(CommandDenied, match="MAV_CMD_NAV_LAND: MAV_RESULT_DENIED"):
        commands.land(link, 2)  # on the ground
    with pytest.raises(CommandDenied, match="MAV_RESULT_UNSUPPORTED"):
        commands.send_command(link, 2, 31999)
    commands.hold(link, 1)
    deadline = time.monotonic() + 3.0
    while link.snapshot(1).mode != "AUTO.LOITER" and time.monotonic() < deadline:
        time.sleep(0.05)
    assert link.snapshot(1).mode == "AUTO.LOITER"


@contextmanager
def silent_vehicle(port: int, sysid: int) -> Iterator[list[tuple[int, int]]]:
    """A vehicle that heartbeats to 127.0.0.1:port at 5 Hz and never answers; yields the
    (command, confirmation) of every COMMAND_LONG it receives, as they arrive."""
    got: list[tuple[int, int]] = []
    stop = threading.Event()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.2)
    mav = mavlink2.MAVLink(None, sysid, 1)
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = True

    def loop() -> None:
        next_beat = 0.0
        while not stop.is_set():
            if time.monotonic() >= next_beat:
                sock.sendto(mav.heartbeat_encode(2, 12, 1, 0, 3).pack(mav), ("127.0.0.1", port))
                mav.seq = (mav.seq + 1) % 256
                next_beat = time.monotonic() + 0.2
            try:
                data = sock.recv(65535)
            except TimeoutError:
                continue
            for m in parser.parse_buffer(data) or ():
                if m.get_type() == "COMMAND_LONG":
                    got.append((int(m.command), int(m.confirmation)))

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    try:
        yield got
    finally:
        stop.set()
        thread.join()
        sock.close()


def test_a_vehicle_that_never_answers_is_a_link_error() -> None:
    mission = load_mission(MISSION)
    block = reserve_block(1)  # a free, locked port for the link to listen on
    try:
        port = block.api_port(0)
        with Link([f"udpin:127.0.0.1:{port}"], mission.world.geo_origin) as silent:
            with silent_vehicle(port, sysid=9) as got:
                silent.wait_for_vehicles([9], 5.0)
                t0 = time.monotonic()
                with pytest.raises(
                    LinkError, match=r"did not answer .*\(9 tries, 0.5 s each\)"
                ) as info:
                    commands.arm(silent, 9)
                elapsed = time.monotonic() - t0
            assert not isinstance(info.value, CommandDenied)
            # 9 tries, each with the next confirmation, each waiting 0.5 s for its ACK: never
            # quicker than 4.5 s (a busy machine only adds, hence the generous upper bound)
            arms = [c for cmd, c in got if cmd == commands.MAV_CMD_COMPONENT_ARM_DISARM]
            assert arms == list(range(9)), got
            assert 9 * 0.5 - 0.01 <= elapsed < 30.0, elapsed
            with pytest.raises(LinkError, match=r"system id\(s\) 4, 5"):
                silent.wait_for_vehicles([9, 4, 5], 0.3)
    finally:
        block.release()


def test_tlog_holds_both_directions_per_vehicle(link: Link, logs: Path) -> None:
    for sysid in (1, 2):  # something sent to each (not left to the tests that ran before)
        commands.set_message_interval(link, sysid, 33, 0.1)

    def both_ways(sysid: int) -> bool:
        return {m.get_srcSystem() for m in tlog_messages(logs / f"sys{sysid}.tlog")} >= {sysid, 255}

    wait_for(lambda: both_ways(1) and both_ways(2), 10.0, "both directions in the tlogs")
    for sysid in (1, 2):
        msgs = tlog_messages(logs / f"sys{sysid}.tlog")
        assert {m.get_srcSystem() for m in msgs} == {sysid, 255}
        sent = [m for m in msgs if m.get_srcSystem() == 255]
        assert sent and all(getattr(m, "target_system", sysid) == sysid for m in sent)


def test_param_set_is_echoed_and_a_refused_value_is_denied(link: Link) -> None:
    from gcs.link.params import set_param_real32

    set_param_real32(link, 2, "COM_DISARM_PRFLT", 23.8)
    with pytest.raises(CommandDenied, match="refused COM_DISARM_PRFLT"):
        set_param_real32(link, 2, "COM_DISARM_PRFLT", 5000.0)  # above the vehicle's bound
    set_param_real32(link, 2, "COM_DISARM_PRFLT", 10.0)  # PX4's default, for the next tests
