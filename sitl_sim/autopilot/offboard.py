"""OFFBOARD setpoints, PX4's way: the stream of SET_POSITION_TARGET_* setpoints (alive while
one came within COM_OF_LOSS_T wall seconds), each new setpoint flown once as a flight task."""

from __future__ import annotations

import math

import numpy as np

from sitl_sim.autopilot.guidance import Task, Velocity, goto_or_hold
from sitl_sim.dynamics.plant import FloatArray


class OffboardStream:
    """The last offboard setpoint (position or velocity), when it came, and whether it is new."""

    def __init__(self) -> None:
        self._last_wall = -math.inf
        self._generation = 0
        self._used_generation = -1
        self._pos_m: FloatArray | None = None
        self._vel_mps: FloatArray | None = None

    def receive(self, wall: float, pos_m: FloatArray | None, vel_mps: FloatArray | None) -> None:
        """A valid SET_POSITION_TARGET_* (already checked): keeps the stream alive."""
        self._last_wall = wall
        changed = not (_same(pos_m, self._pos_m) and _same(vel_mps, self._vel_mps))
        if changed:
            self._pos_m, self._vel_mps = pos_m, vel_mps
            self._generation += 1

    def keep_alive(self, wall: float) -> None:
        """A setpoint came but is not flown (outside the geofence): the stream is alive."""
        self._last_wall = wall

    def alive(self, wall: float, loss_timeout_s: float) -> bool:
        """True while the last setpoint is at most ``loss_timeout_s`` wall seconds old."""
        return wall - self._last_wall <= loss_timeout_s

    @property
    def pending(self) -> bool:
        """True when the last setpoint has not been flown yet (False before any was taken)."""
        has_setpoint = self._pos_m is not None or self._vel_mps is not None
        return has_setpoint and self._generation != self._used_generation

    def fly_again(self) -> None:
        """Make the last setpoint pending again (on entering a mode that follows it)."""
        self._used_generation = -1

    def take_task(
        self, start_m: FloatArray, t: float, cruise_mps: float, accel_mps2: float
    ) -> Task:
        """The task that flies the last setpoint from ``start_m``; it is no longer pending."""
        self._used_generation = self._generation
        if self._pos_m is not None:
            return goto_or_hold(start_m, self._pos_m, cruise_mps, accel_mps2, t, None)
        assert self._vel_mps is not None
        return Velocity(start_m, self._vel_mps, t)


def _same(a: FloatArray | None, b: FloatArray | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return bool(np.allclose(a, b, atol=1e-3))
