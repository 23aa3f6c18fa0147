"""Random well-formed MAVLink messages with random field values never crash a vehicle."""

from __future__ import annotations

import json
import socket
import time
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from sitl_sim import Fleet

HANDLED = [
    "COMMAND_LONG",
    "COMMAND_INT",
    "SET_POSITION_TARGET_LOCAL_NED",
    "SET_POSITION_TARGET_GLOBAL_INT",
    "PARAM_REQUEST_LIST",
    "PARAM_REQUEST_READ",
    "PARAM_SET",
    "TIMESYNC",
    "PING",
    "MISSION_CLEAR_ALL",
    "MISSION_SET_CURRENT",
    "MISSION_COUNT",
    "MISSION_ITEM_INT",
    "MISSION_ITEM",
    "MISSION_REQUEST_LIST",
    "MISSION_REQUEST_INT",
    "MISSION_REQUEST",
    "MISSION_ACK",
    "HEARTBEAT",
    "SET_MODE",
    "MANUAL_CONTROL",
    "RC_CHANNELS",
]
COMMANDS = [400, 22, 21, 20, 176, 300, 224, 510, 511, 512, 519, 520, 31000]
CLASSES = {cls.msgname: cls for cls in mavlink2.mavlink_map.values() if cls.msgname in HANDLED}
INT_RANGES = {
    "uint8_t": (0, 255),
    "int8_t": (-128, 127),
    "uint16_t": (0, 65535),
    "int16_t": (-32768, 32767),
    "uint32_t": (0, 2**32 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
}
FLOATS = st.one_of(
    st.floats(width=32, allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, 1.0, 6.0, 4.0, 21196.0, 30.0, 148.0, 242.0, 65.6, -1.0]),
)


def field_value(name: str, ftype: str, length: int) -> st.SearchStrategy[Any]:
    if ftype == "char":
        return st.binary(max_size=max(1, length))
    if ftype in ("float", "double"):
        base = FLOATS
    elif name == "target_system":
        base = st.sampled_from([0, 1, 1, 1, 2, 255])
    elif name == "target_component":
        base = st.sampled_from([0, 1, 1, 190])
    elif name == "command":
        base = st.sampled_from(COMMANDS)
    else:
        lo, hi = INT_RANGES[ftype]
        small = st.integers(min_value=max(lo, -3), max_value=min(hi, 10))
        base = st.one_of(small, st.integers(min_value=lo, max_value=hi))
    if length:
        return st.lists(base, min_size=length, max_size=length)
    return base


@st.composite
def messages(draw: st.DrawFn) -> Any:
    cls = CLASSES[draw(st.sampled_from(sorted(CLASSES)))]
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
    values = [draw(field_value(n, types[n], lengths.get(n, 0))) for n in cls.fieldnames]
    return cls(*values)


class Sender:
    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.addr = ("127.0.0.1", port)
        self.mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)

    def send(self, msg: Any) -> None:
        try:
            data = msg.pack(self.mav)
        except Exception:  # a value pymavlink itself cannot encode: not a well-formed message
            return
        self.sock.sendto(data, self.addr)


def _heartbeats(port: int, seconds: float) -> int:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.settimeout(0.2)
    mav = mavlink2.MAVLink(None)
    mav.robust_parsing = True
    count = 0
    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end:
            try:
                data = sock.recv(65535)
            except TimeoutError:
                continue
            count += sum(1 for m in mav.parse_buffer(data) or () if m.get_type() == "HEARTBEAT")
    finally:
        sock.close()
    return count


@pytest.mark.sitl(vehicles=1, speed=10)
def test_random_messages_never_crash_a_vehicle(sitl_fleet: Fleet) -> None:
    sim = sitl_fleet
    sender = Sender(sim.vehicles[0].listen_port)
    # airborne first, so that random input also meets the in-flight logic
    sender.send(mavlink2.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    time.sleep(0.3)
    sender.send(mavlink2.MAVLink_command_long_message(1, 1, 22, 0, 0, 0, 0, 0, 0, 0, 12.0))
    time.sleep(1.0)

    @settings(max_examples=400, deadline=None, suppress_health_check=list(HealthCheck))
    @given(st.lists(messages(), min_size=1, max_size=4), st.binary(max_size=40))
    def fuzz(batch: list[Any], garbage: bytes) -> None:
        for msg in batch:
            sender.send(msg)
        sender.sock.sendto(garbage, sender.addr)
        time.sleep(0.002)

    fuzz()
    assert sim.alive()
    assert _heartbeats(sim.vehicles[0].api_port, 1.5) >= 5  # 1 Hz simulated at --speed 10
    assert sim.log_dir is not None
    log = Path(sim.log_dir) / "vehicle-1.log"
    errors = [json.loads(x) for x in log.read_text().splitlines() if "handler_error" in x]
    assert errors == []
