"""The ground station trusts only its vehicles (issue 16, section 1), on real sitl-sim
vehicles over loopback: forged packets (an emergency HEARTBEAT, a GLOBAL_POSITION_INT 200 m
away, a STATUSTEXT) claiming a real vehicle's system id change nothing the link shows, sends
still go to the real vehicle, the .tlog holds no forged sample, and the drops are counted by
reason and reported at a limited rate. Unsigned link: a second local socket cannot take a
vehicle over (its route is pinned). Signed link: unsigned, MAVLink 1, wrongly signed and
future-stamped packets are dropped even when they come from the vehicle's own address, and a
correctly signed packet stamped a year ahead does not lock the vehicle out."""

from __future__ import annotations

import hashlib
import socket
import time
from collections.abc import Iterator
from contextlib import ExitStack
from pathlib import Path

import pytest
from fly_support import DATA, RELAY_PORT_SHIFT, tlog_messages, wait_for
from forge_support import (
    FORGED_TEXT,
    MAV,
    YEAR_S,
    InjectingRelay,
    encoder,
    forgeries,
    mavlink1_heartbeat,
)

from gcs.link import Link, TlogWriter
from gcs.link.connection import TlogFactory
from gcs.link.mission_upload import download_mission
from gcs.link.rejects import MAX_LINES, OTHER_ADDRESS
from gcs.link.tlog import read_track
from gcs.mission.spec import load_mission
from gcs.signing.check import BAD_SIGNATURE, FUTURE, MAVLINK1, REPLAYED, STALE, UNSIGNED
from gcs.signing.key import SigningKey, load_signing_key
from sitl_sim import Fleet

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

MISSION = DATA / "fly_2v2g.toml"
GEO = load_mission(MISSION).world.geo_origin
STARTS = {i + 1: a.start_m for i, a in enumerate(load_mission(MISSION).agents)}
ROUNDS = 5
WRONG_KEY = hashlib.sha256(b"not the fleet key").digest()


def _tlogs(folder: Path) -> TlogFactory:
    return lambda sysid: TlogWriter(folder / f"sys{sysid}.tlog")


def _assert_untouched(link: Link, sysid: int) -> None:
    """The link's view of the vehicle is the real one: on its pad, not crashed, no forged
    STATUSTEXT, every track sample at the start."""
    snap = link.snapshot(sysid)
    assert not snap.crashed and snap.on_ground and snap.p_world_m is not None
    start = STARTS[sysid]
    assert max(abs(a - b) for a, b in zip(snap.p_world_m, start, strict=True)) < 1.0
    texts = [t for _, _, t in link.vehicle(sysid).drain_statustexts()]
    assert FORGED_TEXT not in texts
    track, _ = link.vehicle(sysid).track_from(0)
    assert track and all(abs(s.p_world_m[1] - start[1]) < 1.0 for s in track)


def _assert_tlog_clean(path: Path, sysid: int) -> None:
    """The .tlog (what reports read back) holds only the vehicle's own packets."""
    start = STARTS[sysid]
    track = read_track(path, GEO)
    assert track and all(abs(s.p_world_m[1] - start[1]) < 1.0 for s in track)
    msgs = [m for m in tlog_messages(path) if m.get_srcSystem() == sysid]
    assert not [m for m in msgs if m.get_type() == "STATUSTEXT" and m.text == FORGED_TEXT]
    assert not [
        m
        for m in msgs
        if m.get_type() == "HEARTBEAT" and m.system_status == MAV.MAV_STATE_EMERGENCY
    ]


def _wait_handled(link: Link, sysid: int, drops: dict[str, int]) -> None:
    """Until the forgeries were handled: dropped as expected, or (a failure) believed."""
    wait_for(
        lambda: link.rejected_counts(sysid) == drops or link.snapshot(sysid).crashed,
        10.0,
        "the forgeries to be handled",
    )


def _heartbeats_go_on(link: Link, sysid: int) -> None:
    seen = link.snapshot(sysid).heartbeats
    wait_for(lambda: link.snapshot(sysid).heartbeats >= seen + 2, 15.0, "heartbeats go on")


def _nothing_received(sock: socket.socket) -> bool:
    sock.settimeout(0.3)
    try:
        sock.recv(65535)
    except TimeoutError:
        return True
    return False


def test_unsigned_link_keeps_each_vehicle_on_its_own_address(tmp_path: Path) -> None:
    warnings: list[str] = []
    with ExitStack() as stack:
        fleet = stack.enter_context(Fleet(MISSION, speed=1, log_dir=tmp_path, wait_armable=False))
        vehicle = fleet.vehicles[0]
        link = stack.enter_context(
            Link([vehicle.pymavlink_url], GEO, tlog_factory=_tlogs(tmp_path),
                 on_warning=warnings.append)
        )  # fmt: skip
        link.wait_for_vehicles([1], 60.0)
        forger = stack.enter_context(socket.socket(socket.AF_INET, socket.SOCK_DGRAM))
        forger.bind(("127.0.0.1", 0))
        mav = encoder(1)
        for _ in range(ROUNDS):
            for packet in forgeries(mav, GEO):
                forger.sendto(packet, ("127.0.0.1", vehicle.api_port))
        want = {OTHER_ADDRESS: 3 * ROUNDS}
        _wait_handled(link, 1, want)
        _assert_untouched(link, 1)
        assert link.rejected_counts(1) == want
        assert download_mission(link, 1) == []  # sends reach the real vehicle
        link.send_gcs_heartbeats()
        assert _nothing_received(forger)  # and never the forger
        _heartbeats_go_on(link, 1)
        mine = [w for w in warnings if "system id 1: other address" in w]
        assert len(mine) == 1, warnings  # the first at once, the rest later in one line
        assert link.sysids() == [1]
    _assert_tlog_clean(tmp_path / "sys1.tlog", 1)


def test_a_configured_vehicle_address_cannot_be_taken_by_speaking_first(tmp_path: Path) -> None:
    """Unsigned, whoever speaks first for a system id would own it; not a vehicle whose
    address is configured (as the embedded simulator's layout allows)."""
    with ExitStack() as stack:
        fleet = stack.enter_context(Fleet(MISSION, speed=1, log_dir=tmp_path, wait_armable=False))
        v = fleet.vehicles[0]
        port = v.api_port + RELAY_PORT_SHIFT
        relay = InjectingRelay(v.api_port, v.listen_port, port, loss=0.0)  # not yet relaying
        link = stack.enter_context(
            Link([f"udpin:127.0.0.1:{port}"], GEO, vehicle_addresses={1: relay.source_address})
        )
        forger = stack.enter_context(socket.socket(socket.AF_INET, socket.SOCK_DGRAM))
        forger.bind(("127.0.0.1", 0))
        for _ in range(ROUNDS):
            for packet in forgeries(encoder(1), GEO):
                forger.sendto(packet, ("127.0.0.1", port))
        want = {OTHER_ADDRESS: 3 * ROUNDS}
        wait_for(
            lambda: link.rejected_counts(1) == want or link.sysids() != [],
            10.0,
            "the forgeries to be handled",
        )
        assert link.sysids() == [] and link.rejected_counts(1) == want
        stack.enter_context(relay)  # now the vehicle speaks
        link.wait_for_vehicles([1], 30.0)
        _assert_untouched(link, 1)
        assert download_mission(link, 1) == []


@pytest.fixture(scope="module")
def signed(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Fleet, SigningKey]]:
    """Two signed sitl-sim vehicles and their key."""
    folder = tmp_path_factory.mktemp("trust")
    key_file = folder / "fleet.key"
    key_file.write_text("trust-test-passphrase\n")
    with Fleet(
        MISSION, speed=1, log_dir=folder / "sim", wait_armable=False,
        extra_args=["--signing-key-file", str(key_file)],
    ) as fleet:  # fmt: skip
        yield fleet, load_signing_key(key_file)


def test_signed_link_drops_forgeries_from_the_vehicles_own_address(
    signed: tuple[Fleet, SigningKey], tmp_path: Path
) -> None:
    """An attacker on the vehicle's path (or spoofing its address): only signing helps."""
    fleet, key = signed
    v = fleet.vehicles[0]
    with ExitStack() as stack:
        relay = stack.enter_context(
            InjectingRelay(v.api_port, v.listen_port, v.api_port + RELAY_PORT_SHIFT, loss=0.0)
        )
        link = stack.enter_context(
            Link([f"udpin:127.0.0.1:{v.api_port + RELAY_PORT_SHIFT}"], GEO, signing_key=key,
                 tlog_factory=_tlogs(tmp_path))
        )  # fmt: skip
        link.wait_for_vehicles([1], 60.0)
        ahead = encoder(1, key=key.secret, t_unix_s=time.time() + YEAR_S)  # the vehicle's stream
        for _ in range(ROUNDS):
            packets = [*forgeries(encoder(1), GEO), mavlink1_heartbeat(1)]
            packets += forgeries(encoder(1, key=WRONG_KEY), GEO) + forgeries(ahead, GEO)
            for packet in packets:
                relay.inject(packet)
        want = {UNSIGNED: 3 * ROUNDS, MAVLINK1: ROUNDS, BAD_SIGNATURE: 3 * ROUNDS,
                FUTURE: 3 * ROUNDS}  # fmt: skip
        _wait_handled(link, 1, want)
        _assert_untouched(link, 1)
        assert link.rejected_counts(1) == want
        _heartbeats_go_on(link, 1)  # not locked out by the year-ahead stamp
        assert download_mission(link, 1) == []
    _assert_tlog_clean(tmp_path / "sys1.tlog", 1)


def test_signed_link_drops_forgeries_from_another_socket(
    signed: tuple[Fleet, SigningKey], tmp_path: Path
) -> None:
    fleet, key = signed
    v = fleet.vehicles[1]
    warnings: list[str] = []
    with ExitStack() as stack:
        link = stack.enter_context(
            Link([v.pymavlink_url], GEO, signing_key=key, tlog_factory=_tlogs(tmp_path),
                 on_warning=warnings.append)
        )  # fmt: skip
        link.wait_for_vehicles([2], 60.0)
        forger = stack.enter_context(socket.socket(socket.AF_INET, socket.SOCK_DGRAM))
        forger.bind(("127.0.0.1", 0))
        for _ in range(ROUNDS):
            for mav in (encoder(2), encoder(2, key=WRONG_KEY), encoder(2, key=key.secret),
                        encoder(9), encoder(9, key=WRONG_KEY)):  # fmt: skip
                for packet in forgeries(mav, GEO):
                    forger.sendto(packet, ("127.0.0.1", v.api_port))

        # the correctly signed ones from the forger's socket are dropped as from another
        # address, or, when a packet of the vehicle's stream with a later timestamp came
        # first (a loaded machine), as replayed or stale: dropped either way
        def handled() -> bool:  # sysid 9's forgeries follow sysid 2's in every round
            by_vehicle = link.rejected_by_vehicle()
            return (sum(by_vehicle.get(2, {}).values()) >= 9 * ROUNDS
                    and sum(by_vehicle.get(9, {}).values()) >= 6 * ROUNDS)  # fmt: skip

        wait_for(lambda: handled() or link.snapshot(2).crashed, 10.0, "the forgeries handled")
        _assert_untouched(link, 2)
        got = link.rejected_counts(2)
        signed_elsewhere = sum(got.get(r, 0) for r in (OTHER_ADDRESS, REPLAYED, STALE))
        assert got.get(UNSIGNED) == got.get(BAD_SIGNATURE) == 3 * ROUNDS, got
        assert signed_elsewhere == 3 * ROUNDS and sum(got.values()) == 9 * ROUNDS, got
        want = got
        assert link.rejected_by_vehicle()[9] == {UNSIGNED: 3 * ROUNDS, BAD_SIGNATURE: 3 * ROUNDS}
        assert link.sysids() == [2]  # a forged vehicle is never discovered
        assert download_mission(link, 2) == []
        link.send_gcs_heartbeats()
        assert _nothing_received(forger)
        _heartbeats_go_on(link, 2)
        # one line per (vehicle, reason), MAX_LINES at most in a period: on a loaded machine
        # the signed forgeries split over more reasons (replayed, stale) than the budget
        # holds, and a reason past it is summed up or waits for the next period
        missing = [r for r in want if not any(f"system id 2: {r}" in w for w in warnings)]
        for reason in want:
            assert len([w for w in warnings if f"system id 2: {reason}" in w]) <= 1, warnings
        assert len(warnings) <= MAX_LINES, warnings
        full = len(warnings) == MAX_LINES
        assert not missing or full, (missing, warnings)
        assert [w for w in warnings if "system id 2: unsigned" in w], warnings  # the first
    _assert_tlog_clean(tmp_path / "sys2.tlog", 2)
