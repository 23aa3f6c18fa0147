"""Random well-formed MAVLink messages with random field values never crash a vehicle: it
keeps running and heartbeating, never crashes or reports a handler error, and afterwards a
clean ground station still takes it up to a commanded altitude, where it holds."""

from __future__ import annotations

import json
import math
import socket
import time
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mav_raw_client import RawClient
from pymavlink.dialects.v20 import common as mavlink2

from sitl_sim import Fleet, FleetVehicle, VehicleTruth

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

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


CMD_ARM, CMD_TAKEOFF, CMD_SET_MODE = 400, 22, 176
HOLD = (1, 4, 3)  # DO_SET_MODE: custom mode, PX4 AUTO, LOITER
TARGET_Z_M = 4.0
"""Where the clean ground station sends the vehicle after the fuzz (world z, m)."""


def _sane(state: VehicleTruth) -> bool:
    numbers = (*state.position_world_m, *state.velocity_world_mps)
    return all(math.isfinite(v) for v in numbers) and not state.crashed


def _fly_to_target(vehicle: FleetVehicle, client: RawClient, timeout_s: float) -> VehicleTruth:
    """Whatever state the fuzz left the vehicle in (armed or not, any mode, in the air or on
    the ground): arm it once it rests if it is disarmed, then take off to TARGET_Z_M, until
    the simulator shows it holding there. Fails on a crash, non-finite state or timeout."""
    port, sysid = vehicle.listen_port, vehicle.sysid
    takeoff = (0.0, 0.0, 0.0, math.nan, math.nan, math.nan, vehicle.origin_lla[2] + TARGET_Z_M)
    ours = False  # our take-off is the one flown (not one the fuzz sent)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        state = vehicle.fresh_truth(timeout_s=10.0)
        assert _sane(state), state
        if state.in_air and state.mode == "AUTO.LOITER" and _near_target(state):
            return state
        ours = ours and state.mode == "AUTO.TAKEOFF"
        if not state.armed and not state.in_air:  # resting on the ground
            client.command_ack(port, sysid, CMD_SET_MODE, *HOLD)
            client.command_ack(port, sysid, CMD_ARM, 1)
        elif state.armed and not ours:  # AMSL altitude, as PX4 takes it
            ours = client.command_ack(port, sysid, CMD_TAKEOFF, *takeoff) == 0
        time.sleep(0.2)  # else: falling after a disarm, or climbing
    raise AssertionError(
        f"vehicle {sysid} did not climb to z = {TARGET_Z_M} m after the fuzz: {vehicle.truth()}"
    )


def _near_target(state: VehicleTruth) -> bool:
    return abs(state.position_world_m[2] - TARGET_Z_M) < 0.3


@pytest.mark.sitl(vehicles=1, speed=10)
def test_random_messages_never_crash_a_vehicle(sitl_fleet: Fleet) -> None:
    sim = sitl_fleet
    sender = Sender(sim.vehicles[0].listen_port)
    # airborne first, so that random input also meets the in-flight logic
    sender.send(mavlink2.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    sim.vehicles[0].wait_for(lambda s: s.armed, 20.0, "armed")
    sender.send(mavlink2.MAVLink_command_long_message(1, 1, 22, 0, 0, 0, 0, 0, 0, 0, 12.0))
    sim.vehicles[0].wait_for(lambda s: s.in_air, 20.0, "in the air")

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
    # it still flies: a clean ground station takes it to TARGET_Z_M, and it holds there
    client = RawClient()
    try:
        held = _fly_to_target(sim.vehicles[0], client, 90.0)
        later = sim.vehicles[0].wait_for(lambda s: s.t_s >= held.t_s + 5.0, 30.0, "5 s more")
        assert _sane(later) and later.in_air and later.mode == "AUTO.LOITER", later
        drift = math.dist(later.position_world_m, held.position_world_m)
        assert drift < 0.3, (held, later)
    finally:
        client.close()
    assert sim.log_dir is not None
    log = Path(sim.log_dir) / "vehicle-1.log"
    errors = [json.loads(x) for x in log.read_text().splitlines() if "handler_error" in x]
    assert errors == []
