"""The autopilot's flight-task factories: climb, go to, descend and hold, and the RTL and
landing sequences made of them. A factory makes its task when the task before it is done,
from where that one left the vehicle (see :mod:`sitl_sim.autopilot.task_plan`)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from sitl_sim.autopilot.guidance import Descend, Hold, HoldFor, Task, goto_or_hold
from sitl_sim.autopilot.params import ParamStore
from sitl_sim.dynamics.ground import GroundModel
from sitl_sim.dynamics.plant import FloatArray

MIN_TAKEOFF_HEIGHT_M = 0.5
"""A take-off climbs at least this far above the ground, m."""
LAND_XY_RADIUS_M = 0.1
"""A landing descends once the vehicle is this close to the landing point, m."""

TaskFactory = Callable[[FloatArray, float], Task]
"""Makes a task from its start point (world, m) and start time (simulated s)."""


class FlightTasks:
    """Task factories with the vehicle's parameters (speeds, acceptance radius) and ground."""

    def __init__(
        self, params: ParamStore, ground: GroundModel, ground_here_m: Callable[[], float]
    ) -> None:
        self.params = params
        self.ground = ground
        self._ground_here_m = ground_here_m
        self.speed_override_mps: float | None = None
        """Cruise speed set by a mission's DO_CHANGE_SPEED (None: MPC_XY_CRUISE), m/s."""

    def cruise_mps(self) -> float:
        """Horizontal cruise speed now, m/s."""
        return self.speed_override_mps or self.params.get("MPC_XY_CRUISE")

    def accel_mps2(self) -> float:
        """Horizontal acceleration limit, m/s²."""
        return self.params.get("MPC_ACC_HOR")

    def radius_m(self) -> float:
        """Waypoint acceptance radius, m."""
        return self.params.get("NAV_ACC_RAD")

    def climb(self, z_m: float) -> TaskFactory:
        """Climb vertically to ``z_m`` (at least MIN_TAKEOFF_HEIGHT_M above the ground)."""

        def make(start: FloatArray, t: float) -> Task:
            target = start.copy()
            target[2] = max(z_m, self._ground_here_m() + MIN_TAKEOFF_HEIGHT_M)
            speed = self.params.get("MPC_TKO_SPEED")
            return goto_or_hold(start, target, speed, self.accel_mps2(), t, self.radius_m())

        return make

    def goto(self, point_m: FloatArray, radius_m: float | None = None) -> TaskFactory:
        """Fly to a point at cruise speed (radius None: NAV_ACC_RAD)."""

        def make(start: FloatArray, t: float) -> Task:
            r = radius_m if radius_m is not None else self.radius_m()
            return goto_or_hold(start, point_m, self.cruise_mps(), self.accel_mps2(), t, r)

        return make

    def goto_xy(self, xy_m: tuple[float, float], radius_m: float | None = None) -> TaskFactory:
        """Fly to (x, y) at the altitude the task starts at."""

        def make(start: FloatArray, t: float) -> Task:
            target = np.array([xy_m[0], xy_m[1], start[2]])
            r = radius_m if radius_m is not None else self.radius_m()
            return goto_or_hold(start, target, self.cruise_mps(), self.accel_mps2(), t, r)

        return make

    def descend(self) -> TaskFactory:
        """Descend at MPC_LAND_SPEED to the ground under the start point."""

        def make(start: FloatArray, t: float) -> Task:
            ground = self.ground.height_m(float(start[0]), float(start[1]), float(start[2]))
            return Descend(start, ground, self.params.get("MPC_LAND_SPEED"), self.accel_mps2(), t)

        return make

    def hold_for(self, point_m: FloatArray, duration_s: float) -> TaskFactory:
        """Hold at a point for a while."""
        return lambda start, t: HoldFor(point_m, t, duration_s)

    def hold_for_here(self, duration_s: float, point_m: FloatArray | None) -> TaskFactory:
        """Wait a while at ``point_m`` (None: where the task starts, e.g. a delay in the air);
        a point on the ground keeps the motors idle (a delay before the take-off)."""
        if point_m is not None:
            return self.hold_for(point_m, duration_s)
        return lambda start, t: HoldFor(start, t, duration_s)

    def hold(self) -> TaskFactory:
        """Hold where the task starts, until replaced."""
        return lambda start, t: Hold(start)

    def land_at(self, xy_m: tuple[float, float]) -> list[TaskFactory]:
        """Fly over (x, y), then descend there."""
        return [self.goto_xy(xy_m, LAND_XY_RADIUS_M), self.descend()]

    def return_to_launch(self, p_m: FloatArray, home_m: FloatArray) -> list[TaskFactory]:
        """From ``p_m``: climb to RTL_RETURN_ALT above home (never down), fly home, land."""
        return_z = max(float(p_m[2]), float(home_m[2]) + self.params.get("RTL_RETURN_ALT"))
        home_xy = (float(home_m[0]), float(home_m[1]))
        return [self.climb(return_z), *self.land_at(home_xy)]
