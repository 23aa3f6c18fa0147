"""A vehicle streams to a client that talks to its own port only once that client sent a valid
(with signing: correctly signed) MAVLink message; garbage or unsigned senders get nothing."""

from __future__ import annotations

import hashlib
import socket
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from sitl_sim import Fleet, FleetVehicle

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

KEY = hashlib.sha256(b"peer-test-passphrase").digest()


def _heartbeat(signed: bool) -> bytes:
    mav = mavlink2.MAVLink(None, srcSystem=250, srcComponent=190)
    if signed:
        mav.signing.secret_key, mav.signing.sign_outgoing = KEY, True
        mav.signing.timestamp = int((time.time() - 1420070400) * 100_000)
    return bytes(mav.heartbeat_encode(6, 8, 0, 0, 4).pack(mav))


def _stream_after(port: int, datagrams: list[bytes], listen_s: float = 1.5) -> int:
    """Datagrams a fresh socket gets from the vehicle after sending these to its port."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(0.1)
        got = 0
        deadline = time.monotonic() + listen_s
        while time.monotonic() < deadline:
            for data in datagrams:
                sock.sendto(data, ("127.0.0.1", port))
            try:
                while time.monotonic() < deadline and sock.recv(4096):
                    got += 1
            except TimeoutError:
                pass
        return got


@pytest.mark.sitl(vehicles=1, speed=1)
def test_garbage_gets_no_stream_a_heartbeat_does(sitl_vehicle: FleetVehicle) -> None:
    port = sitl_vehicle.listen_port
    assert _stream_after(port, [b"\x00garbage\xfd\x01" * 8]) == 0
    assert _stream_after(port, [_heartbeat(signed=False)]) > 10


def test_with_signing_only_a_signed_sender_gets_the_stream(tmp_path: Path) -> None:
    key_file = tmp_path / "key"
    key_file.write_text("peer-test-passphrase\n")
    with Fleet(
        vehicles=1, speed=1, allow_failure_injection=False,
        extra_args=["--signing-key-file", str(key_file)],
    ) as fleet:  # fmt: skip
        port = fleet.vehicles[0].listen_port
        assert _stream_after(port, [_heartbeat(signed=False)]) == 0
        assert _stream_after(port, [_heartbeat(signed=True)]) > 10
