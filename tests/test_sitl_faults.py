"""Faults in real sitl-sim processes over loopback: link impairment (rates, reproducibility,
duplicates, delays and reordering), 50 mission uploads through 30 % loss each way with the
ground station's link layer, and MAV_CMD_INJECT_FAILURE (link lost and restored, motor
failure and crash, DENIED without SYS_FAILURE_EN, scheduled injection at a simulated time)."""

from __future__ import annotations

import itertools
import json
import statistics
import struct
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from mav_raw_client import RawClient, from_system

from gcs.frames import GeoOrigin, degE7
from gcs.link import Link
from gcs.link.mission_upload import download_mission, upload_mission
from gcs.mission.items import MissionItem
from gcs.mission.spec import DEFAULT_ORIGIN_LLA
from sitl_sim import Fleet
from sitl_sim.process.ports import reserve_block

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

PACKETS = 400
LOSS, DUP = 0.3, 0.2
IMPAIRED = ["--link-loss", str(LOSS), "--link-dup", str(DUP), "--link-delay-ms", "20:120"]
MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED, MAV_RESULT_UNSUPPORTED = 0, 2, 3
CMD_INJECT_FAILURE, CMD_ARM, CMD_TAKEOFF = 420, 400, 22
MAV_STATE_EMERGENCY = 6


def _listening_on_api_ports(n_vehicles: int, which: Sequence[int]) -> tuple[int, list[RawClient]]:
    """A free port block's offset K for ``n_vehicles``, with a RawClient already listening on
    the API port of each vehicle in ``which`` (so that nothing the simulator sends from its
    first packet on is missed). The block's lock is released once they listen, for
    ``Fleet(port_offset=K)`` to take it again; meanwhile a free-block search skips it, since
    its API ports are bound."""
    block = reserve_block(n_vehicles)
    clients: list[RawClient] = []
    try:
        clients += [RawClient(block.api_port(i)) for i in which]
    except BaseException:
        for c in clients:
            c.close()
        raise
    finally:
        block.release()
    return block.offset, clients


def _sitl(*args: str) -> subprocess.Popen[str]:
    cmd = [sys.executable, "-m", "sitl_sim", *args]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_bad_fault_flags_exit_2_with_a_message() -> None:
    cases = {
        ("--link-loss", "1.0"): "--link-loss must be a probability in [0, 1)",
        ("--link-dup", "-0.1"): "--link-dup must be a probability",
        ("--link-delay-ms", "50:10"): "need 0 <= A <= B",
        ("--link-delay-ms", "soon"): "expected A:B in milliseconds",
        ("--inject-failure", "1.0:7:105:1"): "no vehicle with system id 7",
        ("--inject-failure", "1.0:1:105:4"): "unsupported failure",
        ("--inject-failure", "x:1:105:1"): "expected a time in s",
    }
    procs = {k: _sitl("--vehicles", "2", *k) for k in cases}
    for k, proc in procs.items():
        _out, err = proc.communicate(timeout=60)
        assert proc.returncode == 2, (k, err)
        assert cases[k] in err and "Traceback" not in err, (k, err)


# -- impairment -----------------------------------------------------------------------------
def _unwrap(seqs: list[int]) -> list[int]:
    """MAVLink seq (mod 256) to packet indices, reordering of less than 128 allowed."""
    out, top = [], -1
    for s in seqs:
        base = top - 127
        idx = base + ((s - base) % 256)
        out.append(idx)
        top = max(top, idx)
    return out


def _heard(client: RawClient, sysid: int) -> list[int]:
    seqs = [m.get_seq() for _, m in client.messages() if m.get_srcSystem() == sysid]
    return _unwrap(seqs)


def _run_impaired(tmp: Path) -> tuple[list[int], list[int], list[tuple[int, float]]]:
    """Vehicles 1, 2 passive (their indices as heard), vehicle 3 pinged (seq, RTT)."""
    off, listeners = _listening_on_api_ports(3, range(3))
    try:
        fleet = Fleet(
            vehicles=3, speed=4, seed=5, extra_args=IMPAIRED, log_dir=tmp, port_offset=off,
            wait_armable=False, allow_failure_injection=False,
        )  # fmt: skip
        with fleet:
            sent: dict[int, float] = {}
            pinger = listeners[2]
            for n in range(200):
                sent[n] = time.monotonic()
                pinger.send(fleet.vehicles[2].listen_port, pinger.mav.ping_encode(n, n, 0, 0))
                time.sleep(0.01)
            deadline = time.monotonic() + 20
            while (
                time.monotonic() < deadline
                and min(max(_heard(c, s + 1), default=0) for s, c in enumerate(listeners[:2]))
                < PACKETS + 50
            ):
                time.sleep(0.1)
            t_s = fleet.vehicles[0].fresh_truth().t_s  # the delayed stragglers: 2 s simulated
            fleet.vehicles[0].wait_for(lambda s: s.t_s > t_s + 2.0, 30.0, "2 s simulated")
        heard = [[i for i in _heard(c, s + 1) if i < PACKETS] for s, c in enumerate(listeners[:2])]
        pongs = {}
        for t, m in pinger.messages():
            if m.get_type() == "PING" and m.get_srcSystem() == 3 and m.seq not in pongs:
                pongs[m.seq] = t - sent[m.seq]
        return heard[0], heard[1], sorted(pongs.items())
    finally:
        for c in listeners:
            c.close()


def test_impairment_rates_duplicates_delays_and_reproducibility(tmp_path: Path) -> None:
    a1, a2, pongs = _run_impaired(tmp_path / "a")
    b1, b2, _ = _run_impaired(tmp_path / "b")
    assert Counter(a1) == Counter(b1) and Counter(a2) == Counter(b2)  # same seed: same fate
    assert Counter(a1) != Counter(a2)  # each vehicle its own random stream
    for heard in (a1, a2):
        copies = Counter(heard)
        delivered = len(copies) / PACKETS
        doubled = sum(1 for c in copies.values() if c == 2) / len(copies)
        assert abs(delivered - (1 - LOSS)) < 0.08, delivered
        assert abs(doubled - DUP) < 0.08, doubled
        assert max(copies.values()) == 2
        inversions = sum(1 for x, y in itertools.pairwise(heard) if y < x)
        assert inversions > 20  # 20..120 ms delays reorder a 160 packet/s stream
    answered = len(pongs) / 200  # a ping and its answer each cross the lossy link
    assert abs(answered - (1 - LOSS) ** 2) < 0.15, answered
    rtts = [rtt for _, rtt in pongs]
    # 20..120 ms each way: never under 40 ms (a busy machine only adds), spread out by the
    # random delays; the generous bound on the median only catches delays gone wrong
    assert min(rtts) >= 0.040, min(rtts)
    assert max(rtts) - min(rtts) > 0.080, (min(rtts), max(rtts))
    assert statistics.median(rtts) < 1.0, statistics.median(rtts)


def test_fifty_uploads_at_30_percent_loss_each_way(tmp_path: Path) -> None:
    """Ten vehicles at once, five uploads each, through the simulator's own impairment
    (30 % loss each way, 10 % duplicates, 0-40 ms delays), with gcs.link's upload."""
    geo = GeoOrigin(*DEFAULT_ORIGIN_LLA)
    sysids = list(range(1, 11))
    impaired = ["--link-loss", "0.3", "--link-dup", "0.1", "--link-delay-ms", "0:40"]
    lat0, lon0 = degE7(DEFAULT_ORIGIN_LLA[0]), degE7(DEFAULT_ORIGIN_LLA[1])

    def items(sysid: int, n: int) -> list[MissionItem]:
        return [
            MissionItem(s, 16, lat_e7=lat0 + 1000 * sysid + 10 * n + s, lon_e7=lon0,
                        alt_m=2.0 + s, current=s == 0)
            for s in range(4)
        ]  # fmt: skip

    fleet = Fleet(
        vehicles=10, seed=11, extra_args=impaired, log_dir=tmp_path, wait_armable=False,
        allow_failure_injection=False,
    )  # fmt: skip
    with fleet, Link([fleet.vehicles[0].gcs_pymavlink_url], geo) as link:
        link.wait_for_vehicles(sysids, 30.0)

        def five_uploads(sysid: int) -> int:
            return sum(upload_mission(link, sysid, items(sysid, n)) for n in range(5))

        t0 = time.monotonic()
        with ThreadPoolExecutor(len(sysids)) as pool:
            retries = list(pool.map(five_uploads, sysids))
            elapsed = time.monotonic() - t0
            got = dict(
                zip(sysids, pool.map(lambda s: download_mission(link, s), sysids), strict=True)
            )
    for s in sysids:
        assert [(i.seq, i.lat_e7, i.alt_m) for i in got[s]] == [
            (i.seq, i.lat_e7, i.alt_m) for i in items(s, 4)
        ]
        log = (tmp_path / f"vehicle-{s}.log").read_text().splitlines()
        installed = [e["items"] for e in map(json.loads, log) if e["event"] == "mission"]
        assert installed == [4] * 5, (s, installed)  # never half a mission, never twice
    assert sum(retries) > 50
    print(f"50 uploads at 30 % loss each way: {elapsed:.1f} s, retries per vehicle {retries}")


# -- failure injection ----------------------------------------------------------------------
def _param_set_int(client: RawClient, port: int, sysid: int, name: str, value: int) -> None:
    raw = struct.unpack("<f", struct.pack("<i", value))[0]
    client.send(port, client.mav.param_set_encode(sysid, 1, name.encode(), raw, 6))


def _times_ms(client: RawClient, sysid: int) -> list[int]:
    return [
        int(m.time_boot_ms)
        for _, m in client.messages()
        if m.get_srcSystem() == sysid and m.get_type() == "ATTITUDE"
    ]


def _wait_for_sim_time(client: RawClient, sysid: int, time_ms: int, timeout_s: float) -> None:
    """Wait until ``sysid`` has sent an ATTITUDE stamped ``time_ms`` of simulated time or
    later; fail with the newest stamp seen after ``timeout_s`` wall seconds."""
    deadline = time.monotonic() + timeout_s
    while (newest := max(_times_ms(client, sysid), default=-1)) < time_ms:
        assert time.monotonic() < deadline, (
            f"vehicle {sysid} did not reach simulated time {time_ms} ms within {timeout_s:g} s"
            f" (newest ATTITUDE at {newest} ms)"
        )
        time.sleep(0.1)


def test_failure_injection_link_loss_motor_failure_denied_and_scheduled(tmp_path: Path) -> None:
    off, (v2_stream,) = _listening_on_api_ports(3, [1])  # vehicle 2's stream from its start
    client = RawClient()
    scheduled = ["--inject-failure", "6.0:2:105:1", "--inject-failure", "9.0:2:105:0"]
    try:
        fleet = Fleet(
            vehicles=3, speed=2, extra_args=scheduled, log_dir=tmp_path, port_offset=off,
            allow_failure_injection=False,  # SYS_FAILURE_EN = 0, as on PX4
        )  # fmt: skip
        with fleet:
            p1, p3 = fleet.vehicles[0].listen_port, fleet.vehicles[2].listen_port
            assert client.command_ack(p1, 1, CMD_INJECT_FAILURE, 105, 1) == MAV_RESULT_DENIED
            for port, sysid in ((p1, 1), (p3, 3)):
                _param_set_int(client, port, sysid, "SYS_FAILURE_EN", 1)
            assert client.wait_for(from_system(3, "PARAM_VALUE"), 3.0) is not None
            assert client.command_ack(p1, 1, CMD_INJECT_FAILURE, 0, 1) == MAV_RESULT_UNSUPPORTED
            assert client.command_ack(p1, 1, CMD_INJECT_FAILURE, 105, 6) == MAV_RESULT_UNSUPPORTED
            # link lost: the ACK goes out, then nothing; OK brings it back
            assert client.command_ack(p1, 1, CMD_INJECT_FAILURE, 105, 1) == MAV_RESULT_ACCEPTED
            v3 = fleet.vehicles[2]  # simulated time, not wall time: the same under load
            t_s = v3.fresh_truth().t_s
            v3.wait_for(lambda s: s.t_s > t_s + 0.6, 30.0, "0.6 s simulated")
            quiet_from = time.monotonic()
            t_s = v3.fresh_truth().t_s  # two 1 Hz heartbeat periods of simulated time
            v3.wait_for(lambda s: s.t_s > t_s + 4.0, 30.0, "4 s simulated")
            assert client.wait_for(from_system(1, "HEARTBEAT"), 0.0, quiet_from) is None
            assert client.wait_for(from_system(3, "HEARTBEAT"), 0.0, quiet_from) is not None
            assert client.command_ack(p1, 1, CMD_INJECT_FAILURE, 105, 0) == MAV_RESULT_ACCEPTED
            assert client.wait_for(from_system(1, "HEARTBEAT"), 10.0, quiet_from) is not None
            # motor failure in flight: it falls, hits the ground and is crashed
            assert client.command_ack(p3, 3, CMD_ARM, 1) == MAV_RESULT_ACCEPTED
            assert client.command_ack(p3, 3, CMD_TAKEOFF) == MAV_RESULT_ACCEPTED
            up = client.wait_for(
                lambda m: from_system(3, "LOCAL_POSITION_NED")(m) and m.z < -0.8, 20.0
            )
            assert up is not None, "vehicle 3 did not climb"
            failed_at = time.monotonic()
            assert client.command_ack(p3, 3, CMD_INJECT_FAILURE, 101, 1) == MAV_RESULT_ACCEPTED
            hb = client.wait_for(
                lambda m: from_system(3, "HEARTBEAT")(m) and m.system_status == MAV_STATE_EMERGENCY,
                10.0,
                failed_at,
            )
            assert hb is not None and not hb.base_mode & 128
            crash = client.wait_for(
                lambda m: from_system(3, "STATUSTEXT")(m) and "Crash" in m.text, 5.0, failed_at
            )
            assert crash is not None and "motor failure" in crash.text
            assert client.command_ack(p3, 3, CMD_ARM, 1) == MAV_RESULT_DENIED
            _wait_for_sim_time(v2_stream, 2, 10_000, 60.0)  # vehicle 2's scheduled gap is over
    finally:
        v2_stream.close()
        client.close()
    times = _times_ms(v2_stream, 2)
    gaps = [(a, b) for a, b in itertools.pairwise(times) if b - a > 1000]
    assert len(gaps) == 1, gaps
    before, after = gaps[0]
    assert 5_900 <= before <= 6_100 and 9_000 <= after <= 9_150, gaps
    log = (tmp_path / "vehicle-2.log").read_text()
    assert log.count('"event": "failure"') == 2 and "schedule t=6s" in log
    assert '"event": "crash"' in (tmp_path / "vehicle-3.log").read_text()
