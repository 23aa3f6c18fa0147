"""What each MAVLink service of a vehicle sees of it: narrow views instead of the whole vehicle.

The telemetry builders, the command handlers, failure injection, the parameter protocol and
the offboard input are typed against these protocols, never against
:class:`sitl_sim.mavlink.vehicle.Vehicle`: each names the few things its service reads or
calls, so a service cannot reach into the autopilot, the endpoint or the plant state beyond
them, and each can be driven by a small fake in tests. The Vehicle satisfies all of them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

from gcs.frames import GeoOrigin
from sitl_sim.autopilot.battery_failsafe import BatteryFailsafe
from sitl_sim.autopilot.mission_items import MissionItem
from sitl_sim.autopilot.modes import FlightMode
from sitl_sim.dynamics.battery import Battery
from sitl_sim.dynamics.plant import FloatArray


class Outbox(Protocol):
    """Where a service's messages and run-log lines go."""

    @property
    def mav(self) -> Any:
        """The vehicle's pymavlink encoder (``*_encode``)."""

    def send(self, msg: Any) -> None:
        """Send one message now."""

    def statustext(self, severity: int, text: str) -> None:
        """STATUSTEXT and a run-log line."""

    def record(self, event: str, **fields: Any) -> None:
        """One run-log line."""


class FlightStatus(Protocol):
    """The autopilot's state that telemetry reports."""

    armed: bool
    crashed: bool
    mode: FlightMode
    landed_state: int
    home_m: FloatArray

    @property
    def prearm_ok(self) -> bool:
        """Every arming check passes."""

    @property
    def flying(self) -> bool:
        """The NMPC drives the motors."""

    @property
    def mission(self) -> Sequence[MissionItem]:
        """The stored mission."""

    @property
    def mission_finished(self) -> bool:
        """The last item was reached."""

    @property
    def current_seq(self) -> int:
        """The mission's current item."""


class ParamReader(Protocol):
    """Reading one parameter by name."""

    def get(self, name: str) -> float:
        """The parameter's value."""


class TelemetrySource(Protocol):
    """What the telemetry builders read: the encoder, the flight status, the body's state."""

    mav: Any
    """The vehicle's pymavlink encoder."""
    origin: GeoOrigin
    x: FloatArray
    """The plant state (position, velocity, attitude), world frame."""
    rates_rps: FloatArray
    position_error_m: FloatArray
    """The reported position's noise, world m."""
    time_boot_ms: int
    armed_time_s: float

    @property
    def autopilot(self) -> FlightStatus:
        """The autopilot, as far as telemetry reports it."""

    @property
    def params(self) -> ParamReader:
        """The vehicle's parameters (BAT_ENDURANCE_S)."""

    @property
    def battery(self) -> Battery:
        """The pack: charge, voltage, current."""

    @property
    def battery_failsafe(self) -> BatteryFailsafe:
        """The battery warning level reached."""


class AutopilotCommands(FlightStatus, Protocol):
    """The autopilot's commands (each returns a MAV_RESULT; set_current whether it did)."""

    def arm(self, t: float) -> int: ...
    def disarm(self, t: float, force: bool) -> int: ...
    def takeoff(self, t: float, alt_world_z: float | None) -> int: ...
    def land(self, t: float) -> int: ...
    def rtl(self, t: float) -> int: ...
    def set_mode(self, t: float, wall: float, mode: FlightMode) -> int: ...
    def start_mission(self, t: float, first: int) -> int: ...
    def set_current(self, t: float, seq: int) -> bool: ...
    def reposition(self, t: float, point_m: FloatArray) -> int: ...


class StreamIntervals(Protocol):
    """SET_MESSAGE_INTERVAL / GET_MESSAGE_INTERVAL on the telemetry streams."""

    def set_interval(self, msg_id: int, interval_us: float) -> bool:
        """Re-time a stream; False if it is unknown."""

    def interval_us(self, msg_id: int) -> int:
        """A stream's interval (-1 disabled, 0 unknown)."""


class FailureInjector(Protocol):
    """Failure injection of one vehicle (:class:`sitl_sim.mavlink.failures.VehicleFaults`)."""

    def inject(self, t: float, unit: int, failure_type: int, instance: int, source: str) -> int:
        """Apply a failure; returns the MAV_RESULT."""


class CommandTarget(TelemetrySource, Protocol):
    """What the command handlers use: the autopilot's commands, the stream intervals,
    answers sent after the COMMAND_ACK, failure injection, and (REQUEST_MESSAGE) any
    telemetry message."""

    sysid: int

    @property
    def autopilot(self) -> AutopilotCommands:
        """The autopilot, with its commands."""

    @property
    def scheduler(self) -> StreamIntervals:
        """The telemetry streams' intervals."""

    @property
    def faults(self) -> FailureInjector:
        """Failure injection (MAV_CMD_INJECT_FAILURE)."""

    def send_after_ack(self, msg: Any) -> None:
        """A command's answer, sent right after its COMMAND_ACK."""

    def statustext(self, severity: int, text: str) -> None: ...


class FaultAutopilot(Protocol):
    """What failure injection reads of the autopilot, and the forced disarm it may do."""

    armed: bool
    crashed: bool

    @property
    def in_air(self) -> bool:
        """Not landed."""

    def ground_here_m(self) -> float:
        """Ground height under the vehicle."""

    def disarm(self, t: float, force: bool) -> int:
        """Disarm (forced: also in the air)."""


class FaultTarget(Protocol):
    """What failure injection may touch of a vehicle: its id, state, autopilot, packet filter,
    messages and crash."""

    sysid: int
    x: FloatArray

    @property
    def autopilot(self) -> FaultAutopilot:
        """The autopilot, as failure injection sees it."""

    packet_filter: Any
    """The endpoint's packet filter (an ImpairedLink once failures need one)."""

    def statustext(self, severity: int, text: str) -> None: ...
    def record(self, event: str, **fields: Any) -> None: ...
    def crash(self, t: float, what: str, other_sysid: int | None = None) -> None: ...


class OffboardAutopilot(Protocol):
    """The autopilot's side of OFFBOARD setpoints."""

    home_m: FloatArray

    def offboard_setpoint(
        self, wall: float, pos_m: FloatArray | None, vel_mps: FloatArray | None
    ) -> None:
        """A checked setpoint, world frame (position or velocity)."""
