"""Failure injection, PX4's way: MAV_CMD_INJECT_FAILURE (420) and scheduled failures.

COMMAND_LONG / COMMAND_INT 420: param1 failure unit, param2 failure type, param3 instance
(0 = all). Accepted only while the parameter SYS_FAILURE_EN is 1 (``sitl-sim
--allow-failure-injection`` or PARAM_SET), else MAV_RESULT_DENIED, as PX4 does. Supported:

- FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL (105) + FAILURE_TYPE_OFF (1): the vehicle stops sending
  (its COMMAND_ACK still goes out first). It keeps receiving and obeying, so it still hears
  the ground station's heartbeats and no data-link-loss failsafe applies: it goes on with
  what it was doing (mission, hold...). FAILURE_TYPE_OK (0), by MAVLink or scheduled,
  restores it: it talks again.
- FAILURE_UNIT_SYSTEM_MOTOR (101) + OFF: thrust is lost (any instance: a quadrotor has no
  redundancy). In the air the vehicle falls and, when it hits the ground, is crashed for
  good (MAV_STATE_EMERGENCY, STATUSTEXT "Crash: ..."); on the ground it is disarmed and
  every arming is undone at once. OK repairs the motors of a vehicle that has not crashed.

Other units or types: MAV_RESULT_UNSUPPORTED. ``sitl-sim --inject-failure T_S:SYSID:UNIT:TYPE``
(repeatable) injects one at simulated time T_S whatever SYS_FAILURE_EN says (the operator
asked for it). Every injection is a run-log line ("failure").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink2

from sitl_sim.autopilot.codes import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_UNSUPPORTED,
    SEV_CRITICAL,
    SEV_INFO,
    SEV_WARNING,
)
from sitl_sim.errors import ConfigError
from sitl_sim.mavlink.impairment import ImpairedLink, LinkImpairment
from sitl_sim.mavlink.signing import SigningGuard
from sitl_sim.mavlink.views import CommandTarget, FaultTarget

if TYPE_CHECKING:
    from sitl_sim.mavlink.commands import Command

FAILURE_UNIT_SYSTEM_MOTOR: int = mavlink2.FAILURE_UNIT_SYSTEM_MOTOR
FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL: int = mavlink2.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL
FAILURE_TYPE_OK: int = mavlink2.FAILURE_TYPE_OK
FAILURE_TYPE_OFF: int = mavlink2.FAILURE_TYPE_OFF
UNIT_NAMES = {FAILURE_UNIT_SYSTEM_MOTOR: "motor", FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL: "link"}
SUPPORTED_TYPES = (FAILURE_TYPE_OK, FAILURE_TYPE_OFF)
GROUND_CONTACT_M = 0.01
"""A falling vehicle this close to the ground has hit it, m."""
FALLING_MPS = 0.5
"""Downward speed above which a ground contact is an impact, m/s."""


@dataclass(frozen=True)
class ScheduledFailure:
    """A failure to inject into vehicle ``sysid`` at simulated time ``t_s``."""

    t_s: float
    sysid: int
    unit: int
    failure_type: int
    instance: int = 0


def supported(unit: int, failure_type: int) -> bool:
    """True for the unit/type pairs this simulator implements."""
    return unit in UNIT_NAMES and failure_type in SUPPORTED_TYPES


def parse_scheduled(text: str) -> ScheduledFailure:
    """``T_S:SYSID:UNIT:TYPE`` (e.g. ``8.0:2:105:1``); ConfigError when malformed."""
    parts = text.split(":")
    what = f"--inject-failure {text!r}"
    if len(parts) != 4:
        raise ConfigError(f"{what}: expected T_S:SYSID:UNIT:TYPE, e.g. 8.0:2:105:1")
    try:
        t_s = float(parts[0])
        sysid, unit, ftype = (int(p) for p in parts[1:])
    except ValueError:
        raise ConfigError(f"{what}: expected a time in s and three integers") from None
    if not (math.isfinite(t_s) and 0.0 <= t_s <= 1e7):
        raise ConfigError(f"{what}: time must be in [0, 1e7] s")
    if not supported(unit, ftype):
        raise ConfigError(
            f"{what}: unsupported failure (units 101 motor, 105 MAVLink signal; types 0 OK, 1 OFF)"
        )
    return ScheduledFailure(t_s, sysid, unit, ftype)


class VehicleFaults:
    """The failures of one vehicle and its link/signing hooks."""

    def __init__(self, vehicle: FaultTarget) -> None:
        self.v = vehicle
        self.motors_off = False
        self.thrust_lost_why = "motor failure"
        """Why the motors are off (a crash says so)."""
        self.link_lost = False
        self._mute_pending = False
        self._pending: list[ScheduledFailure] = []
        self._last_vz_mps = 0.0
        self.signing: SigningGuard | None = None

    # -- set-up ----------------------------------------------------------------------------
    def schedule(self, failures: list[ScheduledFailure]) -> None:
        """Failures to inject at their simulated times (this vehicle's only)."""
        mine = [f for f in failures if f.sysid == self.v.sysid]
        self._pending = sorted(mine, key=lambda f: f.t_s)

    def link(self) -> ImpairedLink:
        """The vehicle's packet filter (a pass-through one is installed when there is none)."""
        current = self.v.packet_filter
        if isinstance(current, ImpairedLink):
            return current
        link = ImpairedLink(LinkImpairment(), 0, self.v.sysid)
        self.v.packet_filter = link
        return link

    # -- injection -------------------------------------------------------------------------
    def inject(self, t: float, unit: int, failure_type: int, instance: int, source: str) -> int:
        """Apply a failure; returns the MAV_RESULT."""
        if not supported(unit, failure_type):
            return MAV_RESULT_UNSUPPORTED
        self.v.record("failure", unit=unit, type=failure_type, instance=instance, source=source)
        if unit == FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL:
            self._link_failure(failure_type == FAILURE_TYPE_OFF)
        else:
            self._motor_failure(t, failure_type == FAILURE_TYPE_OFF)
        return MAV_RESULT_ACCEPTED

    def _link_failure(self, off: bool) -> None:
        if off:
            self.v.statustext(SEV_CRITICAL, "Failure injected: MAVLink signal lost")
            self._mute_pending = True  # after the COMMAND_ACK has gone out
            self.link_lost = True
            return
        self._mute_pending = False
        self.link().muted = False
        if self.link_lost:
            self.link_lost = False
            self.v.statustext(SEV_INFO, "MAVLink signal restored")

    def _motor_failure(self, t: float, off: bool) -> None:
        if not off:
            if self.motors_off and not self.v.autopilot.crashed:
                self.v.statustext(SEV_INFO, "Motor failure cleared")
            self.motors_off = False
            return
        if not self.motors_off:
            self.v.statustext(SEV_CRITICAL, "Failure injected: motor failure, thrust lost")
        self.motors_off, self.thrust_lost_why = True, "motor failure"
        self._disarm_if_landed(t)

    def lose_thrust(self, t: float, why: str) -> None:
        """Thrust gone for good (an empty battery): the vehicle falls as with a motor
        failure, and a crash names ``why``."""
        if not self.motors_off:
            self.v.statustext(SEV_CRITICAL, f"{why}: thrust lost")
        self.motors_off, self.thrust_lost_why = True, why
        self._disarm_if_landed(t)

    def _disarm_if_landed(self, t: float) -> None:
        ap = self.v.autopilot
        if ap.armed and not ap.in_air:
            ap.disarm(t, force=True)
            self.v.statustext(SEV_WARNING, "Motor failure: disarmed")

    # -- the loop --------------------------------------------------------------------------
    def poll(self, t: float, wall: float) -> None:
        """Every receive: deferred mute, due scheduled failures, motors kept off, signing."""
        if self.signing is not None:
            self.signing.poll(wall)
        if self._mute_pending:
            self._mute_pending = False
            self.link().muted = True
        while self._pending and self._pending[0].t_s <= t:
            f = self._pending.pop(0)
            self.inject(t, f.unit, f.failure_type, f.instance, f"schedule t={f.t_s:g}s")
        if self.motors_off:
            self._disarm_if_landed(t)

    def after_step(self, t: float) -> None:
        """After the plant step: a vehicle falling without thrust crashes on the ground."""
        x = self.v.x
        vz = float(x[5])
        falling_mps, self._last_vz_mps = -self._last_vz_mps, vz
        ap = self.v.autopilot
        if not self.motors_off or ap.crashed or not ap.in_air:
            return
        height = float(x[2]) - ap.ground_here_m()
        if height <= GROUND_CONTACT_M and falling_mps > FALLING_MPS:
            why = self.thrust_lost_why.lower()
            self.v.crash(t, f"hit the ground at {falling_mps:.1f} m/s ({why})")


def inject_failure_command(v: CommandTarget, cmd: Command, t: float, wall: float) -> int:
    """MAV_CMD_INJECT_FAILURE handler (DENIED unless SYS_FAILURE_EN = 1)."""
    if v.params.get("SYS_FAILURE_EN") != 1.0:
        v.statustext(SEV_WARNING, "Failure injection disabled: SYS_FAILURE_EN = 0")
        return MAV_RESULT_DENIED
    p1, p2, p3 = cmd.params[0], cmd.params[1], cmd.params[2]
    if not all(math.isfinite(p) and abs(p) < 1e6 for p in (p1, p2, p3)):
        return MAV_RESULT_UNSUPPORTED
    return v.faults.inject(t, int(p1), int(p2), int(p3), "command")
