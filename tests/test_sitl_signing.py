"""MAVLink 2 signing on a real sitl-sim vehicle: an unsigned client (plain pymavlink) can
neither arm it nor change its mission, replays and stale timestamps are rejected, rejections
are reported (rate-limited STATUSTEXT and run log); MAVProxy with the same passphrase arms
it, a signed pymavlink client uploads a mission; the key never shows up in any output; a
missing, empty or malformed key file is a clear error (exit 2)."""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from fly_support import wait_for
from mav_raw_client import RawClient, from_system
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from sitl_sim import Fleet

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

PASSPHRASE = "correct-horse-battery-staple"  # MAVProxy takes one word
KEY = hashlib.sha256(PASSPHRASE.encode()).digest()
CMD_ARM, CMD_REQUEST_MESSAGE = 400, 512
MSG_HOME_POSITION = 242
ARMED = 128


def test_missing_empty_or_malformed_key_file_exits_2(tmp_path: Path) -> None:
    empty, bad = tmp_path / "empty.key", tmp_path / "bad.key"
    empty.write_bytes(b"")
    bad.write_bytes(b"\xff\xfe\x00\x01\x02\x03")
    cases = {
        tmp_path / "missing.key": "does not exist",
        empty: "is empty",
        bad: "is malformed",
    }
    procs = {
        path: subprocess.Popen(
            [
                sys.executable,
                "-m",
                "sitl_sim",
                "--vehicles",
                "1",
                "--signing-key-file",
                str(path),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for path in cases
    }
    for path, proc in procs.items():
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 2, err
        assert err.startswith("sitl-sim: error: signing key file") and cases[path] in err, err
        assert "Traceback" not in err


def _armed(client: RawClient, since: float, timeout_s: float) -> bool | None:
    hb = client.wait_for(from_system(1, "HEARTBEAT"), timeout_s, since)
    return None if hb is None else bool(hb.base_mode & ARMED)


def _unsigned_attempts(sim: Fleet, client: RawClient) -> None:
    port = sim.vehicles[0].listen_port
    assert client.command_ack(port, 1, CMD_ARM, 1, timeout_s=2.0) is None  # no ACK at all
    since = time.monotonic()
    client.send(port, client.mav.mission_count_encode(1, 1, 1, 0))
    assert client.wait_for(from_system(1, "MISSION_REQUEST_INT"), 1.5, since) is None
    assert _armed(client, time.monotonic(), 3.0) is False
    report = client.wait_for(
        lambda m: from_system(1, "STATUSTEXT")(m) and "Signing: rejected" in m.text, 6.0
    )
    assert report is not None


def _mavproxy_arms(sim: Fleet, client: RawClient, state_dir: Path) -> None:
    """MAVProxy driven through stdin: ``signing key PASS`` then ``arm throttle``."""
    cmd = [
        str(Path(sys.executable).parent / "mavproxy.py"),
        "--master", sim.vehicles[0].udpout_url,
        "--state-basedir", str(state_dir), "--default-modules", "signing,arm",
    ]  # fmt: skip
    proc = subprocess.Popen(
        cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")))  # type: ignore[union-attr]
    reader.start()
    assert proc.stdin is not None

    def say(text: str) -> None:
        assert proc.stdin is not None
        proc.stdin.write(text + "\n")
        proc.stdin.flush()

    def wait_line(part: str, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if any(part in line for line in list(lines)):
                return True
            time.sleep(0.05)
        return False

    try:
        say(f"signing key {PASSPHRASE}")  # a signed vehicle streams only to signed senders
        assert wait_line("online system 1", 20.0), lines
        since = time.monotonic()
        say("arm throttle")
        assert wait_line("COMPONENT_ARM_DISARM: ACCEPTED", 10.0), "".join(lines)
        assert _armed(client, since + 0.2, 3.0) is True
        say("disarm")
        assert wait_line("Disarmed by external command", 10.0), lines
        say("exit")
        proc.stdin.close()
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.terminate()  # MAVProxy's own exit can hang on its module threads
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)
        reader.join(5)


def _signed_connection(port: int) -> Any:
    """mavutil's own signing on a MAVLink 2 connection (mavutil speaks MAVLink 1 unless
    MAVLINK20 is set when the dialect is chosen; the test restores that afterwards)."""
    os.environ["MAVLINK20"] = "1"
    mavutil.set_dialect("common")
    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=251)
    conn.setup_signing(KEY, sign_outgoing=True)
    conn.mav.heartbeat_send(6, 8, 0, 0, 0)
    return conn


def _mission_count(conn: Any) -> int:
    for _ in range(5):
        conn.mav.mission_request_list_send(1, 1, 0)
        msg = conn.recv_match(type="MISSION_COUNT", blocking=True, timeout=1.0)
        if msg is not None:
            conn.mav.mission_ack_send(1, 1, 0, 0)
            return int(msg.count)
    raise AssertionError("no MISSION_COUNT for a signed request")


def _signed_upload(conn: Any, lat_e7: int, lon_e7: int) -> int:
    conn.mav.mission_count_send(1, 1, 2, 0)
    while True:
        msg = conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_ACK"], blocking=True, timeout=3)
        assert msg is not None, "vehicle stopped answering a signed upload"
        if msg.get_type() == "MISSION_ACK":
            return int(msg.type)
        conn.mav.mission_item_int_send(
            1, 1, msg.seq, 6, 16, int(msg.seq == 0), 1, 0, 0, 0, 0,
            lat_e7 + 100 * msg.seq, lon_e7, 3.0, 0,
        )  # fmt: skip


def _ack_for(conn: Any, data: bytes, timeout_s: float) -> Any:
    conn.write(data)
    return conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=timeout_s)


def _signing_reports(client: RawClient) -> list[float]:
    """When the vehicle reported rejected packets ("Signing: ..." STATUSTEXT)."""
    return [
        t for t, m in client.messages() if m.get_type() == "STATUSTEXT" and "Signing:" in m.text
    ]


def test_signed_vehicle_obeys_only_signed_clients(tmp_path: Path) -> None:
    key_file = tmp_path / "fleet.key"
    key_file.write_text(PASSPHRASE + "\n")
    logs, stderr = tmp_path / "logs", tmp_path / "sim.err"
    fleet = Fleet(
        vehicles=1, extra_args=["--signing-key-file", str(key_file)], log_dir=logs,
        output_path=stderr, allow_failure_injection=False,
    )  # fmt: skip
    client: RawClient | None = None
    had_v2 = "MAVLINK20" in os.environ
    try:
        with fleet as sim:
            # the vehicle streams to its API port; an unsigned sender gets no stream of its own
            client = RawClient(bind_port=sim.vehicles[0].api_port)
            _unsigned_attempts(sim, client)
            _mavproxy_arms(sim, client, tmp_path / "mavproxy")
            conn = _signed_connection(sim.vehicles[0].listen_port)
            assert _mission_count(conn) == 0  # the unsigned upload changed nothing
            home = client.wait_for(from_system(1, "GLOBAL_POSITION_INT"), 3.0)
            assert home is not None
            assert _signed_upload(conn, home.lat, home.lon) == 0  # MAV_MISSION_ACCEPTED
            assert _mission_count(conn) == 2
            # a replayed signed command is refused; so is a new stream a minute old
            msg = conn.mav.command_long_encode(1, 1, CMD_REQUEST_MESSAGE, 0, MSG_HOME_POSITION,
                                               0, 0, 0, 0, 0, 0)  # fmt: skip
            data = msg.pack(conn.mav)
            assert _ack_for(conn, data, 2.0) is not None
            assert _ack_for(conn, data, 1.0) is None
            stale = mavlink2.MAVLink(None, srcSystem=252, srcComponent=190)
            stale.signing.secret_key, stale.signing.sign_outgoing = KEY, True
            stale.signing.link_id = 9
            stale.signing.timestamp = conn.mav.signing.timestamp - 100_000 * 120
            old = stale.command_long_encode(1, 1, CMD_REQUEST_MESSAGE, 0, MSG_HOME_POSITION,
                                            0, 0, 0, 0, 0, 0).pack(stale)  # fmt: skip
            assert _ack_for(conn, old, 1.0) is None
            conn.close()
            wait_for(lambda: len(_signing_reports(client)) >= 2, 30.0, "the next report")
    finally:
        if client is not None:
            client.close()
        if not had_v2:
            os.environ.pop("MAVLINK20", None)
        mavutil.set_dialect(os.environ.get("MAVLINK_DIALECT", "ardupilotmega"))  # as imported
    assert client is not None
    reports = _signing_reports(client)
    assert len(reports) >= 2, reports  # rejected messages are reported, more than once...
    assert all(b - a >= 4.5 for a, b in itertools.pairwise(reports)), reports  # ...rate-limited
    run_log = (logs / "vehicle-1.log").read_text()
    assert '"event": "signing_rejected"' in run_log
    for path in [stderr, *logs.iterdir()]:
        blob = path.read_bytes()
        assert KEY not in blob and KEY.hex().encode() not in blob, path
        assert PASSPHRASE.encode() not in blob, path
