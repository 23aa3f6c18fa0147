"""Faults in real sitl-sim processes over loopback: link impairment (rates, reproducibility,
duplicates, delays and reordering), 50 mission uploads through 30 % loss each way with the
ground station's link layer, and MAV_CMD_INJECT_FAILURE (link lost and restored, motor
failure and crash, DENIED without SYS_FAILURE_EN, scheduled injection at a simulated time)."""

from __future__ import annotations

import itertools
import json
import struct
import subprocess
import sys
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from mav_raw_client import RawClient, from_system
from sitl_helpers import port_offset, start_sim

from gcs.core.items import MissionItem
from gcs.frames import GeoOrigin, degE7
from gcs.link import Link
from gcs.link.mission_upload import download_mission, upload_mission
from gcs.mission import DEFAULT_ORIGIN_LLA

PACKETS = 400
LOSS, DUP = 0.3, 0.2
IMPAIRED = ["--link-loss", str(LOSS), "--link-dup", str(DUP), "--link-delay-ms", "20:120"]
MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED, MAV_RESULT_UNSUPPORTED = 0, 2, 3
CMD_INJECT_FAILURE, CMD_ARM, CMD_TAKEOFF = 420, 400, 22
MAV_STATE_EMERGENCY = 6


def _sitl(*args: str) -> subprocess.Popen[str]:
    cmd = [sys.executable, "-m", "sitl_sim.cli", *args]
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


def _run_impaired(k: int, tmp: Path) -> tuple[list[int], list[int], list[tuple[int, float]]]:
    """Vehicles 1, 2 passive (their indices as heard), vehicle 3 pinged (seq, RTT)."""
    off = port_offset(k)
    listeners = [RawClient(14540 + off + i) for i in range(3)]
    try:
        args = ["--vehicles", "3", *IMPAIRED, "--seed", "5", "--speed", "4"]
        with start_sim(args, off, 3, log_dir=tmp, wait_armable=False) as sim:
            sent: dict[int, float] = {}
            pinger = listeners[2]
            for n in range(200):
                sent[n] = time.monotonic()
                pinger.send(sim.vehicle_port(2), pinger.mav.ping_encode(n, n, 0, 0))
                time.sleep(0.01)
            deadline = time.monotonic() + 20
            while (
                time.monotonic() < deadline
                and min(max(_heard(c, s + 1), default=0) for s, c in enumerate(listeners[:2]))
                < PACKETS + 50
            ):
                time.sleep(0.1)
            time.sleep(0.5)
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
    a1, a2, pongs = _run_impaired(40, tmp_path / "a")
    b1, b2, _ = _run_impaired(41, tmp_path / "b")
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
    assert min(rtts) >= 0.040 and max(rtts) < 0.240 + 0.2, (min(rtts), max(rtts))


def test_fifty_uploads_at_30_percent_loss_each_way(tmp_path: Path) -> None:
    """Ten vehicles at once, five uploads each, through the simulator's own impairment
    (30 % loss each way, 10 % duplicates, 0-40 ms delays), with gcs.link's upload."""
    off = port_offset(42)
    geo = GeoOrigin(*DEFAULT_ORIGIN_LLA)
    sysids = list(range(1, 11))
    args = ["--vehicles", "10", "--link-loss", "0.3", "--link-dup", "0.1"]
    args += ["--link-delay-ms", "0:40", "--seed", "11"]
    lat0, lon0 = degE7(DEFAULT_ORIGIN_LLA[0]), degE7(DEFAULT_ORIGIN_LLA[1])

    def items(sysid: int, n: int) -> list[MissionItem]:
        return [
            MissionItem(s, 16, lat_e7=lat0 + 1000 * sysid + 10 * n + s, lon_e7=lon0,
                        alt_m=2.0 + s, current=s == 0)
            for s in range(4)
        ]  # fmt: skip

    with (
        start_sim(args, off, 10, log_dir=tmp_path, wait_armable=False),
        Link([f"udpin:127.0.0.1:{14550 + off}"], geo) as link,
    ):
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


def test_failure_injection_link_loss_motor_failure_denied_and_scheduled(tmp_path: Path) -> None:
    off = port_offset(43)
    v2_stream = RawClient(14540 + off + 1)
    client = RawClient()
    args = ["--vehicles", "3", "--speed", "2"]
    args += ["--inject-failure", "6.0:2:105:1", "--inject-failure", "9.0:2:105:0"]
    try:
        with start_sim(args, off, 3, log_dir=tmp_path) as sim:
            p1, p3 = sim.vehicle_port(0), sim.vehicle_port(2)
            assert client.command_ack(p1, 1, CMD_INJECT_FAILURE, 105, 1) == MAV_RESULT_DENIED
            for port, sysid in ((p1, 1), (p3, 3)):
                _param_set_int(client, port, sysid, "SYS_FAILURE_EN", 1)
            assert client.wait_for(from_system(3, "PARAM_VALUE"), 3.0) is not None
            assert client.command_ack(p1, 1, CMD_INJECT_FAILURE, 0, 1) == MAV_RESULT_UNSUPPORTED
            assert client.command_ack(p1, 1, CMD_INJECT_FAILURE, 105, 6) == MAV_RESULT_UNSUPPORTED
            # link lost: the ACK goes out, then nothing; OK brings it back
            assert client.command_ack(p1, 1, CMD_INJECT_FAILURE, 105, 1) == MAV_RESULT_ACCEPTED
            time.sleep(0.3)
            quiet_from = time.monotonic()
            time.sleep(2.0)
            assert client.wait_for(from_system(1, "HEARTBEAT"), 0.0, quiet_from) is None
            assert client.wait_for(from_system(3, "HEARTBEAT"), 0.0, quiet_from) is not None
            assert client.command_ack(p1, 1, CMD_INJECT_FAILURE, 105, 0) == MAV_RESULT_ACCEPTED
            assert client.wait_for(from_system(1, "HEARTBEAT"), 3.0, quiet_from) is not None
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
                5.0,
                failed_at,
            )
            assert hb is not None and not hb.base_mode & 128
            crash = client.wait_for(
                lambda m: from_system(3, "STATUSTEXT")(m) and "Crash" in m.text, 1.0, failed_at
            )
            assert crash is not None and "motor failure" in crash.text
            assert client.command_ack(p3, 3, CMD_ARM, 1) == MAV_RESULT_DENIED
            time.sleep(max(0.0, 10.5 / 2 - (time.monotonic() - failed_at)))
            while max(_times_ms(v2_stream, 2), default=0) < 10_000:
                time.sleep(0.1)  # simulated time 10 s: vehicle 2's scheduled gap is over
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
