"""A vehicle's battery that runs down with flight, as a plant part (pure).

Charge is a fraction of a full pack. It drains by the electrical power the rotors need, in
units of hover power: momentum theory gives rotor power proportional to thrust^1.5, so a
vehicle hovering (thrust = g) drains a full pack in exactly ``endurance_s``, one that climbs or
accelerates (thrust > g) drains faster, one that descends slower. Armed on the ground the
idling motors draw ``IDLE_POWER``; disarmed, nothing. A 4-cell LiPo's voltage falls from
``FULL_V`` to ``EMPTY_V`` with the charge; the current is the hover current times the power.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl_sim.dynamics.plant import GRAVITY_MPS2

IDLE_POWER = 0.05
"""Power of idling motors (armed on the ground), in units of hover power."""
HOVER_CURRENT_A = 10.0
"""Current drawn in a hover, A."""
CELLS = 4
FULL_V = 16.8
"""Pack voltage when full (4.2 V a cell), V."""
EMPTY_V = 14.0
"""Pack voltage when empty (3.5 V a cell), V."""
CAPACITY_MAH = 2500
"""The pack's capacity as BATTERY_STATUS reports it, mAh."""


def power_frac(thrust_mps2: float, flying: bool, armed: bool) -> float:
    """Electrical power in units of hover power."""
    if not armed:
        return 0.0
    if not flying:
        return IDLE_POWER
    return float((max(thrust_mps2, 0.0) / GRAVITY_MPS2) ** 1.5)


@dataclass
class Battery:
    """One pack: its charge and what it draws now."""

    charge_frac: float = 1.0
    """Charge left, 0..1."""
    power_frac: float = 0.0
    """Power drawn at the last step, in units of hover power."""

    def drain(self, dt_s: float, endurance_s: float, power: float) -> None:
        """Draw ``power`` (hover units) for ``dt_s`` from a pack that hovers ``endurance_s``."""
        self.power_frac = power
        if math.isfinite(endurance_s) and endurance_s > 0:
            self.charge_frac = max(0.0, self.charge_frac - dt_s * power / endurance_s)

    @property
    def voltage_v(self) -> float:
        """Pack voltage, V."""
        return EMPTY_V + self.charge_frac * (FULL_V - EMPTY_V)

    @property
    def current_a(self) -> float:
        """Current drawn, A."""
        return HOVER_CURRENT_A * self.power_frac
