"""One simulated vehicle: MAVLink endpoint + autopilot + parameters + mission protocol.

The worker loop (``sitl_sim.process.runner``) owns the plant state of all its vehicles and calls,
every control tick: ``receive(t, wall)``, ``reference(t, wall)`` (NMPC reference or None),
``solve(x_ref)``, then after the plant step ``after_step(t, x)`` and ``send_telemetry(tick)``.
A vehicle ignores every message whose target_system is neither its id nor 0 (and whose
target_component is neither 1 nor 0).
"""

from __future__ import annotations

import json
import struct
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from gcs.frames import GeoOrigin
from gcs.mission.spec import FlightSpec
from sitl_sim.autopilot.battery_failsafe import BatteryFailsafe
from sitl_sim.autopilot.codes import SEV_WARNING
from sitl_sim.autopilot.commander import Autopilot
from sitl_sim.autopilot.datalink_loss import DatalinkLoss
from sitl_sim.autopilot.mission_items import MISSION_TYPE_FENCE, MISSION_TYPE_MISSION, MissionItem
from sitl_sim.autopilot.params import DEFAULT_ENDURANCE_S, ParamStore, default_definitions
from sitl_sim.dynamics.battery import Battery, power_frac
from sitl_sim.dynamics.clock import Rates
from sitl_sim.dynamics.ground import GroundModel
from sitl_sim.dynamics.plant import GRAVITY_MPS2, NX, FloatArray
from sitl_sim.mavlink import commands
from sitl_sim.mavlink.command_dedupe import CommandDedupe
from sitl_sim.mavlink.endpoint import Address, MavEndpoint, PacketFilter
from sitl_sim.mavlink.failures import VehicleFaults
from sitl_sim.mavlink.log_guard import write_log
from sitl_sim.mavlink.mission_protocol import MissionProtocol
from sitl_sim.mavlink.offboard_input import OffboardInput
from sitl_sim.mavlink.param_service import ParamService
from sitl_sim.mavlink.telemetry import (
    BUILDERS,
    MSG_HOME_POSITION,
    MSG_MISSION_CURRENT,
    StreamScheduler,
)


@dataclass(frozen=True)
class VehicleSpec:
    """Everything a worker needs to create vehicle ``index`` (picklable)."""

    index: int
    sysid: int
    start_m: tuple[float, float, float]
    listen: Address
    destinations: tuple[Address, ...]
    log_dir: str | None = None
    endurance_s: float = DEFAULT_ENDURANCE_S
    """Hover time of a full battery (the mission agent's endurance_s), s."""


class Vehicle:
    """A vehicle's software: everything except the plant and the NMPC numerics."""

    def __init__(
        self,
        spec: VehicleSpec,
        rates: Rates,
        origin: GeoOrigin,
        ground: GroundModel,
        flight: FlightSpec,
        packet_filter: PacketFilter | None = None,
    ) -> None:
        self.spec = spec
        self.sysid = spec.sysid
        self.origin = origin
        self.rates = rates
        log_dir = Path(spec.log_dir) if spec.log_dir else None
        tlog = log_dir / f"vehicle-{spec.sysid}.tlog" if log_dir else None
        self.endpoint = MavEndpoint(
            spec.sysid, spec.listen, spec.destinations, packet_filter=packet_filter, tlog_path=tlog
        )
        self.mav = self.endpoint.mav
        self.params = ParamStore(default_definitions(spec.sysid, flight, spec.endurance_s))
        self.autopilot = Autopilot(self.params, origin, np.array(spec.start_m), ground)
        self.scheduler = StreamScheduler(rates)
        self.x = np.zeros(NX)
        self.x[0:3] = spec.start_m
        self.position_error_m: FloatArray = np.zeros(3)  # reported-position noise, world m
        self.crash_reason: str | None = None  # what it crashed on (ground truth, run log)
        self.collided_with_sysid: int | None = None  # the other vehicle of a collision
        self.rates_rps = np.zeros(2)
        self.time_boot_ms = 0
        self.sim_time_s = 0.0
        self.armed_time_s = 0.0
        self.fence: list[MissionItem] = []
        self.rally: list[MissionItem] = []
        self.param_service = ParamService(self.params, self)
        """PARAM_* (sitl_sim.mavlink.param_service): the store and this vehicle's outbox."""
        self.offboard_input = OffboardInput(self.autopilot, origin, self)
        """SET_POSITION_TARGET_* (sitl_sim.mavlink.offboard_input)."""
        self.log: TextIO | None = (
            (log_dir / f"vehicle-{spec.sysid}.log").open("a", encoding="utf-8") if log_dir else None
        )
        self.protocol = MissionProtocol(
            self.send, self.mav, self._commit, self._stored, lambda: self.autopilot.current_seq
        )
        self._dispatch = self._handlers()
        self._after_ack: list[Any] = []
        self._dedupe = CommandDedupe()
        """Retransmitted and duplicated commands are answered, not run again."""
        self.faults = VehicleFaults(self)
        """Injected failures, link mute and signing (sitl_sim.mavlink.failures)."""
        self.datalink = DatalinkLoss(self.autopilot, self.params)
        """The data-link-loss failsafe: NAV_DLL_ACT after COM_DL_LOSS_T without a GCS."""
        self.battery = Battery()
        """The pack (sitl_sim.dynamics.battery): drained by the thrust flown."""
        self.battery_failsafe = BatteryFailsafe(self.autopilot, self.params)
        """Low, critical, emergency levels and COM_LOW_BAT_ACT."""
        self.record("start", start_m=list(spec.start_m), listen=list(spec.listen))

    @property
    def packet_filter(self) -> PacketFilter | None:
        """The endpoint's packet filter (impaired link, mute, signing checks)."""
        return self.endpoint.packet_filter

    @packet_filter.setter
    def packet_filter(self, value: PacketFilter | None) -> None:
        self.endpoint.packet_filter = value

    # -- output ----------------------------------------------------------------------------
    def send(self, msg: Any) -> None:
        """Encode and send one message."""
        self.endpoint.send(msg)

    def send_after_ack(self, msg: Any) -> None:
        """A command's answer (REQUEST_MESSAGE...): sent right after its COMMAND_ACK."""
        self._after_ack.append(msg)

    def record(self, event: str, **fields: Any) -> None:
        """Append one JSON line to the vehicle's run log (when --log-dir is set)."""
        if self.log is None:
            return
        line = {"t_s": round(self.sim_time_s, 3), "sysid": self.sysid, "event": event, **fields}
        if not write_log(self.log, json.dumps(line) + "\n"):
            self.log = None  # a full disk: the vehicle flies on without its run log

    def statustext(self, severity: int, text: str) -> None:
        """STATUSTEXT (50 chars) and a run-log line."""
        self.send(self.mav.statustext_encode(severity, text.encode("ascii", "replace")[:50]))
        self.record("statustext", severity=severity, text=text)

    def flush_events(self) -> None:
        """Turn the autopilot's queued events into MAVLink messages."""
        events, self.autopilot.events = self.autopilot.events, []
        for ev in events:
            if ev.kind == "text":
                self.statustext(ev.value, ev.text)
            elif ev.kind == "reached":
                self.send(self.mav.mission_item_reached_encode(ev.value))
                self.record("item_reached", seq=ev.value)
            elif ev.kind == "current":
                self.send(BUILDERS[MSG_MISSION_CURRENT](self))

    def send_telemetry(self, tick: int) -> None:
        """The streams due at this tick."""
        for msg_id in self.scheduler.due(tick):
            try:
                self.send(BUILDERS[msg_id](self))
            except (ValueError, OverflowError, struct.error) as exc:  # e.g. a non-finite state
                self.record("telemetry_error", message=msg_id, error=repr(exc))

    def close(self) -> None:
        """Release the socket and the log files."""
        self.endpoint.close()
        if self.log is not None:
            self.log.close()
            self.log = None

    # -- the loop --------------------------------------------------------------------------
    def set_time(self, t: float, time_boot_ms: int) -> None:
        """Simulated time of the current tick."""
        self.sim_time_s = t
        self.time_boot_ms = time_boot_ms

    def receive(self, t: float, wall: float) -> None:
        """Handle every message that arrived; never raises on bad input."""
        self.faults.poll(t, wall)
        for msg in self.endpoint.receive():
            try:
                self._handle(msg, t, wall)
            except Exception as exc:  # a message must never kill the vehicle
                self.record("handler_error", message=msg.get_type(), error=repr(exc))
        self.protocol.poll(wall)
        self.flush_events()

    def reference(self, t: float, wall: float, horizon: int, ts_s: float) -> FloatArray | None:
        """NMPC reference for this tick, or None when the motors are idle."""
        ref = self.autopilot.control(t, wall, self.x, horizon, ts_s)
        self.flush_events()
        return None if self.faults.motors_off else ref

    def after_step(
        self, t: float, x_new: FloatArray, dt_s: float, thrust_mps2: float = GRAVITY_MPS2
    ) -> None:
        """Store the new state, derive attitude rates, drain the battery by the thrust
        flown, run detections and failsafes."""
        self.rates_rps = (x_new[6:8] - self.x[6:8]) / dt_s
        self.x = x_new.copy()
        ap = self.autopilot
        if ap.armed:
            self.armed_time_s += dt_s
        power = power_frac(thrust_mps2, ap.in_air and not self.faults.motors_off, ap.armed)
        self.battery.drain(dt_s, self.params.get("BAT_ENDURANCE_S"), power)
        self.battery_failsafe.check(t, self.battery.charge_frac)
        if self.battery.charge_frac <= 0.0 and ap.armed:
            self.faults.lose_thrust(t, "Battery empty")
        was_armed = self.autopilot.armed
        self.autopilot.after_step(t, self.x, time.monotonic())
        if was_armed != self.autopilot.armed:
            self.record("disarmed")
        self.faults.after_step(t)
        self.datalink.check(t, time.monotonic())
        self.flush_events()

    def crash(self, t: float, what: str, other_sysid: int | None = None) -> None:
        """Stop the vehicle for good and say so (``other_sysid``: the vehicle it hit)."""
        self.autopilot.crash(t, what)
        self.crash_reason, self.collided_with_sysid = what, other_sysid
        self.x[3:6] = 0.0
        position = [round(float(v), 3) for v in self.x[0:3]]
        self.record("crash", position_m=position, what=what, other_sysid=other_sysid)
        self.flush_events()

    # -- input -----------------------------------------------------------------------------
    def _handlers(self) -> dict[str, Any]:
        table: dict[str, Any] = {
            "COMMAND_LONG": self._on_command_long,
            "COMMAND_INT": self._on_command_int,
            "SET_POSITION_TARGET_LOCAL_NED": self.offboard_input.on_local,
            "SET_POSITION_TARGET_GLOBAL_INT": self.offboard_input.on_global,
            "PARAM_REQUEST_LIST": self.param_service.on_list,
            "PARAM_REQUEST_READ": self.param_service.on_read,
            "PARAM_SET": self.param_service.on_set,
            "TIMESYNC": self._on_timesync,
            "PING": self._on_ping,
            "MISSION_CLEAR_ALL": self._on_clear,
            "MISSION_SET_CURRENT": self._on_set_current,
            "HEARTBEAT": lambda m, t, w: self.datalink.heard(int(m.type), w),
        }
        for name, fn in self.protocol.handlers.items():
            table[name] = lambda m, t, w, fn=fn: fn(m, (m.get_srcSystem(), m.get_srcComponent()))
        return table

    def _addressed_to_me(self, msg: Any) -> bool:
        target = getattr(msg, "target_system", 0)
        if target not in (0, self.sysid):
            return False
        return getattr(msg, "target_component", 0) in (0, self.endpoint.compid)

    def _handle(self, msg: Any, t: float, wall: float) -> None:
        handler = self._dispatch.get(msg.get_type())
        if handler is None or not self._addressed_to_me(msg):
            return
        handler(msg, t, wall)

    def _on_command_long(self, msg: Any, t: float, wall: float) -> None:
        params = (
            float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4),
            float(msg.param5), float(msg.param6), float(msg.param7),
        )  # fmt: skip
        self._run_command(msg, commands.Command(int(msg.command), params, None), t, wall)

    def _on_command_int(self, msg: Any, t: float, wall: float) -> None:
        params = (
            float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4),
            float(msg.x), float(msg.y), float(msg.z),
        )  # fmt: skip
        self._run_command(msg, commands.Command(int(msg.command), params, int(msg.frame)), t, wall)

    def _run_command(self, msg: Any, cmd: commands.Command, t: float, wall: float) -> None:
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        key = (cmd.command, repr(cmd.params), cmd.frame)  # repr: NaN params compare equal
        confirmation = int(getattr(msg, "confirmation", 0))
        repeat = self._dedupe.repeat_result(sender, key, confirmation, wall)
        if repeat is not None:
            self.send(self.mav.command_ack_encode(cmd.command, repeat, 0, 0, *sender))
            return
        before = (self.autopilot.armed, self.autopilot.mode)
        self._after_ack.clear()
        result = commands.handle(self, cmd, t, wall)
        self._dedupe.ran(sender, key, confirmation, wall, result)
        ack = self.mav.command_ack_encode(
            cmd.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
        )
        self.send(ack)
        for answer in self._after_ack:
            self.send(answer)
        self._after_ack.clear()
        after = (self.autopilot.armed, self.autopilot.mode)
        if after != before:
            self.record("state", armed=after[0], mode=after[1].label, command=cmd.command)
        if after[0] and not before[0]:
            self.send(BUILDERS[MSG_HOME_POSITION](self))  # home is set at arming
        self.flush_events()

    # time ---------------------------------------------------------------------------------
    def _on_timesync(self, msg: Any, t: float, wall: float) -> None:
        if int(msg.tc1) == 0:
            now_ns = round(self.sim_time_s * 1e9)
            self.send(self.mav.timesync_encode(now_ns, int(msg.ts1)))

    def _on_ping(self, msg: Any, t: float, wall: float) -> None:
        if int(msg.target_system) == 0 and int(msg.target_component) == 0:
            self.send(
                self.mav.ping_encode(
                    int(msg.time_usec), int(msg.seq), msg.get_srcSystem(), msg.get_srcComponent()
                )
            )

    # missions -----------------------------------------------------------------------------
    def _commit(self, mission_type: int, items: list[MissionItem]) -> None:
        if mission_type == MISSION_TYPE_MISSION:
            if items and items == self.autopilot.mission:  # the same list again (an upload
                self.record("mission_unchanged", items=len(items))  # restarted after a lost
                return  # final ACK): keep the progress instead of starting over
            if items:
                self.autopilot.set_mission(self.sim_time_s, items)
            else:
                self.autopilot.clear_mission(self.sim_time_s)
            self.record("mission", items=len(items))
        elif mission_type == MISSION_TYPE_FENCE:
            self.fence = list(items)
        else:
            self.rally = list(items)

    def _stored(self, mission_type: int) -> list[MissionItem]:
        if mission_type == MISSION_TYPE_MISSION:
            return self.autopilot.mission
        return self.fence if mission_type == MISSION_TYPE_FENCE else self.rally

    def _on_clear(self, msg: Any, t: float, wall: float) -> None:
        mtype = int(getattr(msg, "mission_type", 0))
        self.protocol.clear(mtype, (msg.get_srcSystem(), msg.get_srcComponent()))

    def _on_set_current(self, msg: Any, t: float, wall: float) -> None:
        if not self.autopilot.set_current(t, int(msg.seq)):
            self.statustext(SEV_WARNING, f"Set current refused: no item {msg.seq}")
            self.send(BUILDERS[MSG_MISSION_CURRENT](self))


def wall_now() -> float:
    """The wall clock the link time-outs use."""
    return time.monotonic()
