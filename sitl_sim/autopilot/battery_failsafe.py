"""Low-battery failsafe, PX4's way (commander side).

The charge left is compared with ``BAT_LOW_THR`` (0.15), ``BAT_CRIT_THR`` (0.07) and
``BAT_EMERGEN_THR`` (0.05), PX4's defaults. Each level is said once (STATUSTEXT) as it is
reached. ``COM_LOW_BAT_ACT`` (PX4's numbering) picks the action of an armed vehicle in the
air: 0 warnings only, 1 return at the critical level (PX4's older value), 2 land at the
critical level, 3 return at the critical level and land at the emergency level. PX4's
default is 0; this simulator's default is 3, so that a vehicle whose battery runs down comes
home. A vehicle already landing, or returning when the action is a return, is left alone.
"""

from __future__ import annotations

import enum

from sitl_sim.autopilot.codes import SEV_CRITICAL, SEV_EMERGENCY, SEV_WARNING
from sitl_sim.autopilot.commander import Autopilot
from sitl_sim.autopilot.modes import FlightMode
from sitl_sim.autopilot.params import ParamStore

ACT_WARN, ACT_RETURN_ONLY, ACT_LAND, ACT_RETURN = 0, 1, 2, 3
"""COM_LOW_BAT_ACT values (PX4's numbering)."""


class BatteryLevel(enum.IntEnum):
    """PX4's battery warning levels (BatteryStatus.msg)."""

    NONE = 0
    LOW = 1
    CRITICAL = 2
    EMERGENCY = 3


def level_of(charge_frac: float, params: ParamStore) -> BatteryLevel:
    """The warning level of this much charge left."""
    if charge_frac <= params.get("BAT_EMERGEN_THR"):
        return BatteryLevel.EMERGENCY
    if charge_frac <= params.get("BAT_CRIT_THR"):
        return BatteryLevel.CRITICAL
    if charge_frac <= params.get("BAT_LOW_THR"):
        return BatteryLevel.LOW
    return BatteryLevel.NONE


class BatteryFailsafe:
    """The battery failsafe of one vehicle: checked every tick with the charge left."""

    def __init__(self, autopilot: Autopilot, params: ParamStore) -> None:
        self.autopilot = autopilot
        self.params = params
        self.level = BatteryLevel.NONE
        """The highest level reached so far (a battery does not charge in flight)."""
        self.actions: list[str] = []
        """The failsafe actions taken ("return", "land"), in order."""

    def check(self, t: float, charge_frac: float) -> None:
        """Say a newly reached level, and act on it."""
        level = level_of(charge_frac, self.params)
        if level <= self.level:
            return
        self.level = level
        ap = self.autopilot
        pct = round(100 * charge_frac)
        action = int(self.params.get("COM_LOW_BAT_ACT"))
        if level is BatteryLevel.LOW:
            ap.text(SEV_WARNING, f"Low battery level ({pct}%): return advised")
            return
        todo = None
        if action == ACT_LAND or (action == ACT_RETURN and level is BatteryLevel.EMERGENCY):
            todo = "land"
        elif action in (ACT_RETURN, ACT_RETURN_ONLY):
            todo = "return"
        severity = SEV_EMERGENCY if level is BatteryLevel.EMERGENCY else SEV_CRITICAL
        name = "Emergency" if level is BatteryLevel.EMERGENCY else "Critical"
        if todo is None or not ap.armed or not ap.in_air or ap.crashed:
            ap.text(severity, f"{name} battery level ({pct}%)")
            return
        busy = {"land": (FlightMode.LAND,), "return": (FlightMode.RTL, FlightMode.LAND)}[todo]
        if ap.mode in busy:
            ap.text(severity, f"{name} battery level ({pct}%)")
            return
        ap.text(severity, f"{name} battery level ({pct}%): failsafe {todo}")
        self.actions.append(todo)
        if todo == "land":
            ap.land(t)
        else:
            ap.rtl(t)
