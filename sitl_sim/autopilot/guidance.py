"""Flight tasks: what the NMPC should follow in each phase of a mode.

A task gives the (N, 8) horizon reference (through ``sitl_sim.autopilot.reference``) and says
when it
is done. Modes are sequences of tasks: TAKEOFF = climb; LAND = descend; RTL = climb, go home,
descend; a mission item is a climb, a go-to or a go-to then descend. A new task starts where
the previous reference stood, so the reference never jumps.
"""

from __future__ import annotations

import numpy as np

from sitl_sim.autopilot.reference import HoldReference, PathReference
from sitl_sim.dynamics.plant import FloatArray

LAND_TARGET_BELOW_GROUND_M = 0.2
"""A descent aims this far below the ground so that the vehicle settles on it, m."""
TABLE_SLACK_ROWS = 2
"""Extra rows past the end of a path's precomputed table, rows."""


class Task:
    """Base task: hold a point; done within ``radius_m`` of it (never when radius is None)."""

    def __init__(self, point_m: FloatArray, radius_m: float | None = None) -> None:
        self.target_m = np.asarray(point_m, dtype=np.float64).copy()
        self._ref: HoldReference | PathReference = HoldReference(self.target_m)
        self.radius_m = radius_m

    def horizon(self, t_s: float, n: int, dt_s: float) -> FloatArray:
        """(n, 8) reference for the NMPC."""
        return self._ref.horizon(t_s, n, dt_s)

    def position_at(self, t_s: float) -> FloatArray:
        """Where the reference stands at t_s."""
        if isinstance(self._ref, PathReference):
            pos: FloatArray = self._ref.states_at(np.array([t_s]))[0, 0:3]
            return pos
        return self.target_m.copy()

    def done(self, t_s: float, p_m: FloatArray, landed: bool) -> bool:
        """True when the task has finished."""
        if self.radius_m is None:
            return False
        return float(np.linalg.norm(p_m - self.target_m)) <= self.radius_m

    @property
    def wants_ground(self) -> bool:
        """True when the task is a descent to the ground."""
        return False


class Hold(Task):
    """Hold a point."""


class HoldFor(Task):
    """Hold a point for a while (a waypoint's hold time); done after ``duration_s``."""

    def __init__(self, point_m: FloatArray, t0_s: float, duration_s: float) -> None:
        super().__init__(point_m)
        self.until_s = t0_s + duration_s

    def done(self, t_s: float, p_m: FloatArray, landed: bool) -> bool:
        return t_s >= self.until_s


class Goto(Task):
    """Fly a straight line at a speed; done within ``radius_m`` of the target."""

    def __init__(
        self,
        start_m: FloatArray,
        target_m: FloatArray,
        speed_mps: float,
        accel_mps2: float,
        t0_s: float,
        radius_m: float | None,
    ) -> None:
        super().__init__(target_m, radius_m)
        pts = np.vstack([np.asarray(start_m, dtype=np.float64), self.target_m])
        self._ref = PathReference(pts, speed_mps, accel_mps2, t0_s)
        self.t0_s = t0_s
        self._table: FloatArray | None = None
        self._table_dt = 0.0

    def horizon(self, t_s: float, n: int, dt_s: float) -> FloatArray:
        """Rows of a table sampled once on the tick grid (the reference is a pure function
        of time and tasks start on ticks): a slice instead of a numpy evaluation per tick."""
        k = (t_s - self.t0_s) / dt_s
        k_int = round(k)
        if abs(k - k_int) > 1e-6 or k_int < 0:
            return self._ref.horizon(t_s, n, dt_s)
        table = self._table_for(dt_s, n)
        idx = np.minimum(np.arange(k_int + 1, k_int + n + 1), len(table) - 1)
        rows: FloatArray = table[idx]
        return rows

    def _table_for(self, dt_s: float, n: int) -> FloatArray:
        if self._table is None or self._table_dt != dt_s:
            ref = self._ref
            assert isinstance(ref, PathReference)
            rows = int(np.ceil((ref.end_time_s - self.t0_s) / dt_s)) + TABLE_SLACK_ROWS
            times: FloatArray = self.t0_s + dt_s * np.arange(rows + 1, dtype=np.float64)
            self._table = ref.states_at(times)
            self._table_dt = dt_s
        return self._table

    @property
    def end_time_s(self) -> float:
        """When the reference reaches the target."""
        ref = self._ref
        assert isinstance(ref, PathReference)
        return ref.end_time_s


class Descend(Goto):
    """Go straight down below the ground; done once the vehicle has landed."""

    def __init__(
        self,
        start_m: FloatArray,
        ground_z_m: float,
        speed_mps: float,
        accel_mps2: float,
        t0_s: float,
    ) -> None:
        target = np.asarray(start_m, dtype=np.float64).copy()
        target[2] = ground_z_m - LAND_TARGET_BELOW_GROUND_M
        super().__init__(start_m, target, speed_mps, accel_mps2, t0_s, 0.0)

    def done(self, t_s: float, p_m: FloatArray, landed: bool) -> bool:
        return landed

    @property
    def wants_ground(self) -> bool:
        return True


def goto_or_hold(
    start_m: FloatArray,
    target_m: FloatArray,
    speed_mps: float,
    accel_mps2: float,
    t0_s: float,
    radius_m: float | None,
) -> Task:
    """A Goto, or a Hold when start and target coincide."""
    if float(np.linalg.norm(np.asarray(target_m) - np.asarray(start_m))) < 1e-6:
        return Hold(target_m, radius_m)
    return Goto(start_m, target_m, speed_mps, accel_mps2, t0_s, radius_m)


class Velocity(Task):
    """Move at a constant world velocity from a start point (offboard velocity setpoints)."""

    def __init__(self, start_m: FloatArray, velocity_mps: FloatArray, t0_s: float) -> None:
        super().__init__(start_m)
        self.velocity_mps = np.asarray(velocity_mps, dtype=np.float64).copy()
        self.t0_s = t0_s

    def horizon(self, t_s: float, n: int, dt_s: float) -> FloatArray:
        times = t_s - self.t0_s + dt_s * np.arange(1, n + 1)
        states = np.zeros((n, 8))
        states[:, 0:3] = self.target_m + times[:, None] * self.velocity_mps
        states[:, 3:6] = self.velocity_mps
        return states

    def position_at(self, t_s: float) -> FloatArray:
        pos: FloatArray = self.target_m + (t_s - self.t0_s) * self.velocity_mps
        return pos
