"""Edges of the fault handling: a refused hold of a returned vehicle, a held vehicle landed
at the end of the flight (or not landing), and a re-assignment whose upload fails.

The first two use a scripted MAVLink peer over loopback UDP (real bytes, real Link, real
FleetCore): sitl-sim refuses DO_SET_MODE only when crashed, that is on the ground, where
nothing is held, so no real vehicle can refuse a hold cheaply. The third flies real sitl-sim
vehicles; a relay spoils the last item of one upload so that the real vehicle rejects it.
"""

from __future__ import annotations

import json
import socket
import threading
import time
from contextlib import ExitStack
from pathlib import Path
from types import TracebackType
from typing import Any

import pytest
from fly_support import DATA, free_udp_port, relay_fleet
from lossy_relay import LossyRelay
from pymavlink.dialects.v20 import common as mavlink2

from gcs.core import events as ev
from gcs.core.fleet import FleetCore
from gcs.core.reporting import write_report
from gcs.mission.spec import load_mission
from gcs.run.folder import RunFolder
from sitl_sim import Fleet

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

MAV_CMD_NAV_LAND, MAV_CMD_DO_SET_MODE = 21, 176
MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED = 0, 2
PX4_AUTO_LOITER_MODE = (4 << 16) | (3 << 24)
ARMED_CUSTOM = 128 | 1
IN_AIR, ON_GROUND = 2, 1


class ScriptedVehicles:
    """Vehicles (system ids 1 and 2) hovering in AUTO.LOITER on one UDP socket: heartbeats
    and EXTENDED_SYS_STATE at 10 Hz to the ground station's port (none from a system id in
    ``silent``); each COMMAND_LONG is recorded and answered with ``answers[command]``
    (default ACCEPTED); an accepted NAV_LAND puts that vehicle on the ground, disarmed."""

    def __init__(self, gcs_port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.02)
        self.gcs = ("127.0.0.1", gcs_port)
        self.enc = {s: mavlink2.MAVLink(None, srcSystem=s, srcComponent=1) for s in (1, 2)}
        self.parser: Any = mavlink2.MAVLink(None)
        self.parser.robust_parsing = True
        self.silent: set[int] = set()
        self.answers: dict[int, int] = {}
        self.grounded: set[int] = set()
        self.commands: list[tuple[int, int]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def _send(self, sysid: int, msg: Any, addr: tuple[str, int]) -> None:
        self.sock.sendto(msg.pack(self.enc[sysid]), addr)
        self.enc[sysid].seq = (self.enc[sysid].seq + 1) % 256

    def _stream(self) -> None:
        for sysid in self.enc:
            if sysid in self.silent:
                continue
            down = sysid in self.grounded
            base = 1 if down else ARMED_CUSTOM
            hb = mavlink2.MAVLink_heartbeat_message(2, 12, base, PX4_AUTO_LOITER_MODE, 4, 3)
            self._send(sysid, hb, self.gcs)
            state = mavlink2.MAVLink_extended_sys_state_message(0, ON_GROUND if down else IN_AIR)
            self._send(sysid, state, self.gcs)

    def _answer(self, msg: Any, addr: tuple[str, int]) -> None:
        sysid, cmd = int(msg.target_system), int(msg.command)
        if sysid not in self.enc:
            return
        self.commands.append((sysid, cmd))
        result = self.answers.get(cmd, MAV_RESULT_ACCEPTED)
        if cmd == MAV_CMD_NAV_LAND and result == MAV_RESULT_ACCEPTED:
            self.grounded.add(sysid)
        ack = mavlink2.MAVLink_command_ack_message(
            cmd, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
        )
        self._send(sysid, ack, addr)

    def _loop(self) -> None:
        next_s = 0.0
        while not self._stop.is_set():
            if time.monotonic() >= next_s:
                next_s = time.monotonic() + 0.1
                self._stream()
            try:
                data, addr = self.sock.recvfrom(65535)
            except (TimeoutError, OSError):
                continue
            for msg in self.parser.parse_buffer(data) or ():
                if msg.get_type() == "COMMAND_LONG":
                    self._answer(msg, addr)

    def __enter__(self) -> ScriptedVehicles:
        self._thread.start()
        return self

    def __exit__(
        self, t: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.sock.close()


def _returned_a1(core: FleetCore, peer: ScriptedVehicles, port: int) -> None:
    """Connect, let A1 (system id 1) go silent until lost, then talk again until returned."""
    core.connect([f"udpin:127.0.0.1:{port}"], 10.0)
    peer.silent.add(1)
    assert core.wait(lambda: core.runs["A1"].lost, 10.0)
    peer.silent.clear()
    assert core.wait(lambda: core.runs["A1"].returned, 10.0)


def _alerts(events: list[ev.Event]) -> list[str]:
    return [e.message for e in events if isinstance(e, ev.Alert)]


def test_a_refused_hold_is_an_alert_and_the_held_vehicle_is_landed_at_the_end() -> None:
    events: list[ev.Event] = []
    bus = ev.EventBus()
    bus.subscribe(events.append)
    core = FleetCore(load_mission(DATA / "fly_2v2g.toml"), bus, lost_after_s=1.0)
    with free_udp_port() as port, ScriptedVehicles(port) as peer:
        peer.answers[MAV_CMD_DO_SET_MODE] = MAV_RESULT_DENIED
        try:
            _returned_a1(core, peer, port)
            success, reason = core.fly_until_done(20.0, reassign=True)  # raises nothing
        finally:
            core.close()
    assert core.runs["A1"].held
    assert (1, MAV_CMD_DO_SET_MODE) in peer.commands
    assert any("A1" in m and "not held" in m and "MAV_RESULT_DENIED" in m for m in _alerts(events))
    refused = [e for e in events if isinstance(e, ev.CommandResult) and e.action == "hold"]
    assert [(e.agent, e.ok) for e in refused] == [("A1", False)]
    assert any("landing held A1" in m for m in _alerts(events))
    assert (1, MAV_CMD_NAV_LAND) in peer.commands and 1 in peer.grounded
    assert (2, MAV_CMD_NAV_LAND) not in peer.commands  # never held: not landed by the core
    assert success and "did not land" not in reason, reason


def test_a_held_vehicle_that_does_not_land_fails_the_flight_and_says_so() -> None:
    core = FleetCore(load_mission(DATA / "fly_2v2g.toml"), lost_after_s=1.0)
    with free_udp_port() as port, ScriptedVehicles(port) as peer:
        peer.answers[MAV_CMD_NAV_LAND] = MAV_RESULT_DENIED
        try:
            _returned_a1(core, peer, port)
            success, reason = core.fly_until_done(20.0, reassign=True, land_patience_s=1.0)
        finally:
            core.close()
    assert not success
    assert "held vehicle(s) A1 did not land within 1 s" in reason, reason


class LastItemSpoiler(LossyRelay):
    """A relay that, while ``spoil`` is set, rewrites the last MISSION_ITEM_INT of each upload
    to the vehicle with latitude 95 deg: the real vehicle rejects the mission
    (MAV_MISSION_INVALID_PARAM5_X) when it gets its last item."""

    spoil = False
    _count = -1
    _parser: Any = None

    def _forward(self, sock: socket.socket, data: bytes, addr: tuple[str, int]) -> None:
        if self.spoil and sock is self._vehicle_side:
            if self._parser is None:
                self._parser = mavlink2.MAVLink(None)
            msgs = self._parser.parse_buffer(data) or []
            kind = msgs[0].get_type() if len(msgs) == 1 else ""
            if kind == "MISSION_COUNT":
                self._count = int(msgs[0].count)
            elif kind == "MISSION_ITEM_INT" and msgs[0].seq == self._count - 1:
                m = msgs[0]
                enc = mavlink2.MAVLink(None, srcSystem=m.get_srcSystem(),
                                       srcComponent=m.get_srcComponent())  # fmt: skip
                enc.seq = m.get_seq()
                m.x = 950_000_000
                data = m.pack(enc)
        super()._forward(sock, data, addr)


def test_a_failed_upload_is_recorded_the_vehicle_held_and_the_goal_replanned(
    tmp_path: Path,
) -> None:
    """3 vehicles, 2 goals, reuse_vehicles: the first assigned vehicle goes silent in flight;
    the spare's upload of its goal is refused (a bad last item): the record says so, the
    spare is held (its records keep no mission) and the goal is planned again without it
    (at once, or once the other vehicle landed at its goal) and reached."""
    text = (DATA / "fly_3v2g.toml").read_text()
    (tmp_path / "m.toml").write_text(
        text.replace("[flight]\n", "[flight]\nreuse_vehicles = true\n")
    )
    mission = load_mission(tmp_path / "m.toml")
    assert mission.flight.reuse_vehicles
    events: list[ev.Event] = []
    bus = ev.EventBus()
    bus.subscribe(events.append)
    core = FleetCore(mission, bus, lost_after_s=3.0)
    with ExitStack() as stack:
        fleet = stack.enter_context(Fleet(mission.path, speed=5, log_dir=tmp_path / "sim"))
        relays, urls = relay_fleet(stack, fleet, LastItemSpoiler)
        core.connect(urls, 60.0)
        stack.callback(core.close)
        plan = core.plan()
        victim = sorted(plan.paths)[0]
        goal = plan.paths[victim].goal
        (spare,) = [a.id for a in mission.agents if a.id not in plan.paths]
        relays[core.runs[spare].sysid - 1].spoil = True
        core.upload()
        core.go()
        assert core.wait(lambda: core.runs[victim].airborne, 30.0)
        relays[core.runs[victim].sysid - 1].loss = 1.0
        success, reason = core.fly_until_done(120.0, reassign=True)
        write_report(core, RunFolder.create(tmp_path / "run"), success, reason)
    first, again = core.reassignments
    assert first.reason == f"{victim} was lost (no heartbeat)"
    assert first.uploaded == {spare: False} and first.new_assignment == {}
    assert first.failed == {spare: f"{goal}: system id {core.runs[spare].sysid} rejected the "
                                   "mission: MAV_MISSION_INVALID_PARAM5_X"}  # fmt: skip
    assert spare not in first.costs and goal in first.unserved_goals
    assert again.reason in (f"{first.reason}; upload to {spare} failed",
                            "vehicle(s) free for unserved goal(s)")  # fmt: skip
    (taker,) = [a for a, g in again.new_assignment.items() if g == goal]
    assert taker not in (spare, victim) and again.uploaded == {taker: True}
    assert success, reason
    assert core.runs[taker].goal_reached and goal in core.reached_goals
    run = core.runs[spare]
    assert run.held and run.mission is None and not run.history and not run.airborne
    assert any(spare in m and "holding it, re-planning without it" in m for m in _alerts(events))
    journal = [e for e in events if isinstance(e, ev.Reassigned)]
    assert journal[0].uploaded == {spare: False} and spare in journal[0].failed
    report = json.loads((tmp_path / "run" / "report.json").read_text())
    assert report["reassignments"][0]["uploaded"] == {spare: False}
    assert spare not in report["reassignments"][0]["new_assignment"]
    assert sorted(report["reached_goals"]) == sorted(g.id for g in mission.goals)
