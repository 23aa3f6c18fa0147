"""PX4-like flight logic of one vehicle: arming, modes, take-off, land, RTL, hold and crashes,
with AUTO.MISSION in :mod:`sitl_sim.autopilot.navigator` and OFFBOARD setpoints in
:mod:`sitl_sim.autopilot.offboard`. Pure: no sockets and no MAVLink, only numbers in and events out.

Each control tick the vehicle calls ``control(t, wall, x)`` for the NMPC reference (None:
motors idle) and, after the plant has moved, ``after_step(t, x)``. Commands return a
MAV_RESULT. Things the outside must report (STATUSTEXT, MISSION_ITEM_REACHED, MISSION_CURRENT)
are queued in ``events``. Times: ``t`` is simulated seconds, ``wall`` is time.monotonic().
"""

from __future__ import annotations

import numpy as np

from gcs.frames import GeoOrigin
from sitl_sim.autopilot.codes import (
    LANDED_IN_AIR,
    LANDED_LANDING,
    LANDED_ON_GROUND,
    LANDED_TAKEOFF,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
    SEV_CRITICAL,
    SEV_EMERGENCY,
    SEV_INFO,
    SEV_WARNING,
    Event,
)
from sitl_sim.autopilot.fence_guard import FenceGuard
from sitl_sim.autopilot.flight_tasks import FlightTasks
from sitl_sim.autopilot.guidance import goto_or_hold
from sitl_sim.autopilot.land_detector import LAND_DETECT_HEIGHT_M, LandDetector, touching
from sitl_sim.autopilot.mission_items import MissionItem
from sitl_sim.autopilot.modes import FlightMode
from sitl_sim.autopilot.navigator import AutoMission
from sitl_sim.autopilot.offboard import OffboardStream
from sitl_sim.autopilot.params import ParamStore
from sitl_sim.autopilot.task_plan import TaskPlan
from sitl_sim.dynamics.ground import GroundModel
from sitl_sim.dynamics.plant import FloatArray

__all__ = [
    "LANDED_IN_AIR",
    "LANDED_LANDING",
    "LANDED_ON_GROUND",
    "LANDED_TAKEOFF",
    "MAV_RESULT_ACCEPTED",
    "MAV_RESULT_DENIED",
    "MAV_RESULT_FAILED",
    "MAV_RESULT_TEMPORARILY_REJECTED",
    "MAV_RESULT_UNSUPPORTED",
    "SEV_CRITICAL",
    "SEV_EMERGENCY",
    "SEV_INFO",
    "SEV_WARNING",
    "Autopilot",
    "Event",
]


class Autopilot:
    """State machine of one vehicle."""

    def __init__(
        self, params: ParamStore, origin: GeoOrigin, start_m: FloatArray, ground: GroundModel
    ) -> None:
        self.params = params
        self.origin = origin
        self.ground = ground
        self.home_m = np.asarray(start_m, dtype=np.float64).copy()
        self.mode = FlightMode.HOLD
        self.armed = False
        self.crashed = False
        self.solver_ready = False
        self.landed_state = LANDED_ON_GROUND
        self.events: list[Event] = []
        self.plan = TaskPlan()
        """The flight task followed now and the ones queued after it."""
        self.tasks = FlightTasks(params, ground, self.ground_here_m)
        """Factories of the flight tasks, with the vehicle's speeds."""
        self.auto_mission = AutoMission(self)
        """The stored mission and its execution in AUTO.MISSION."""
        self.offboard = OffboardStream()
        """The OFFBOARD setpoint stream."""
        self.land_detector = LandDetector(params)
        """Take-off and touch-down detection, auto-disarm timers."""
        self.fence = FenceGuard(self)
        """The geofence (none until a world's is installed) and its GF_ACTION."""
        self._p = self.home_m.copy()

    # -- state -----------------------------------------------------------------------------
    @property
    def mission(self) -> list[MissionItem]:
        """The stored mission (type 0)."""
        return self.auto_mission.items

    @property
    def current_seq(self) -> int:
        """The mission's current item."""
        return self.auto_mission.current_seq

    @property
    def mission_finished(self) -> bool:
        """True once the last item was reached (until the mission or its current item changes)."""
        return self.auto_mission.finished

    @property
    def position_m(self) -> FloatArray:
        """The vehicle's world position at the last tick, m."""
        return self._p

    def text(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT."""
        self.events.append(Event("text", severity, text))

    @property
    def flying(self) -> bool:
        """True while the NMPC drives the motors."""
        task = self.plan.task
        if not self.armed or self.crashed or task is None:
            return False
        if self.landed_state != LANDED_ON_GROUND:
            return True
        return bool(task.target_m[2] > self.ground_here_m() + LAND_DETECT_HEIGHT_M)

    def ground_here_m(self) -> float:
        """Ground height under the vehicle (a roof below it, never a ceiling above it)."""
        return self.ground.height_m(float(self._p[0]), float(self._p[1]), float(self._p[2]))

    @property
    def in_air(self) -> bool:
        """True unless landed."""
        return self.landed_state != LANDED_ON_GROUND

    # -- commands --------------------------------------------------------------------------
    def arm(self, t: float) -> int:
        """MAV_CMD_COMPONENT_ARM_DISARM param1 = 1."""
        if self.armed:
            return MAV_RESULT_ACCEPTED
        reason = self._prearm_failure()
        if reason is not None:
            self.text(SEV_CRITICAL, f"Arming denied: {reason}")
            return MAV_RESULT_DENIED if self.crashed else MAV_RESULT_TEMPORARILY_REJECTED
        self.armed = True
        self.home_m = self._p.copy()
        self.land_detector.on_arm()
        self.text(SEV_INFO, "Armed by external command")
        if self.mode is FlightMode.MISSION:
            self.auto_mission.start_item(t)
        elif self.mode is FlightMode.TAKEOFF:
            self.takeoff(t, None)
        elif self.mode is FlightMode.HOLD:
            self._run_hold(t)
        return MAV_RESULT_ACCEPTED

    def _prearm_failure(self) -> str | None:
        if self.crashed:
            return "vehicle crashed"
        if not self.solver_ready:
            return "NMPC solver not ready"
        if self.landed_state != LANDED_ON_GROUND:
            return "not landed"
        if self.mode in (FlightMode.RTL, FlightMode.LAND):
            return f"cannot arm in {self.mode.label}"
        if self.mode is FlightMode.MISSION and not self.mission:
            return "no valid mission"
        return None

    @property
    def prearm_ok(self) -> bool:
        """True when arming would be accepted now (the PREARM_CHECK health bit)."""
        return self.armed or self._prearm_failure() is None

    def disarm(self, t: float, force: bool) -> int:
        """MAV_CMD_COMPONENT_ARM_DISARM param1 = 0 (force with param2 = 21196)."""
        if not self.armed:
            return MAV_RESULT_ACCEPTED
        if self.landed_state != LANDED_ON_GROUND and not force:
            self.text(SEV_CRITICAL, "Disarming denied: not landed")
            return MAV_RESULT_DENIED
        self._disarm(t, "Disarmed by external command")
        return MAV_RESULT_ACCEPTED

    def disarm_in_air(self, t: float, why: str) -> None:
        """Flight termination: the motors stop wherever the vehicle is (it falls)."""
        self._disarm(t, why)

    def _disarm(self, t: float, why: str) -> None:
        self.armed = False
        self.plan.replace(None)
        self.text(SEV_INFO, why)

    def takeoff(self, t: float, alt_world_z: float | None) -> int:
        """MAV_CMD_NAV_TAKEOFF: climb to an altitude (None: MIS_TAKEOFF_ALT above home)."""
        if not self.armed or self.crashed:
            self.text(SEV_CRITICAL, "Takeoff denied: disarmed")
            return MAV_RESULT_DENIED
        z = alt_world_z if alt_world_z is not None else self.default_takeoff_z()
        if not self.fence.allows(np.array([self._p[0], self._p[1], z]), "Takeoff denied"):
            return MAV_RESULT_DENIED
        self.mode = FlightMode.TAKEOFF
        self.plan.run(t, self._p.copy(), [self.tasks.climb(z)], self._hold_at_target)
        return MAV_RESULT_ACCEPTED

    def default_takeoff_z(self) -> float:
        """World z of a take-off without an altitude: MIS_TAKEOFF_ALT above home, m."""
        return float(self.home_m[2]) + self.params.get("MIS_TAKEOFF_ALT")

    def enter_hold(self, t: float) -> None:
        """Switch to AUTO.LOITER and hold where the vehicle is."""
        self.mode = FlightMode.HOLD
        self._run_hold(t)

    def _run_hold(self, t: float) -> None:
        self.plan.run(t, self._p.copy(), [self.tasks.hold()], None)

    def _hold_at_target(self, t: float) -> None:
        """After a take-off: hold at its target (reached within NAV_ACC_RAD), in AUTO.LOITER."""
        self.mode = FlightMode.HOLD
        self.plan.hold_at_target(self._p)

    def land(self, t: float) -> int:
        """MAV_CMD_NAV_LAND: descend where the vehicle is."""
        if not self.armed or self.landed_state == LANDED_ON_GROUND:
            return MAV_RESULT_DENIED
        self.mode = FlightMode.LAND
        self.plan.run(t, self._p.copy(), [self.tasks.descend()], None)
        return MAV_RESULT_ACCEPTED

    def rtl(self, t: float) -> int:
        """MAV_CMD_NAV_RETURN_TO_LAUNCH: climb, fly home, land."""
        if not self.armed or self.landed_state == LANDED_ON_GROUND:
            return MAV_RESULT_DENIED
        self.mode = FlightMode.RTL
        self.plan.run(t, self._p.copy(), self.tasks.return_to_launch(self._p, self.home_m), None)
        return MAV_RESULT_ACCEPTED

    def set_mode(self, t: float, wall: float, mode: FlightMode) -> int:
        """DO_SET_MODE to one of the supported PX4 modes."""
        if self.crashed:
            return MAV_RESULT_DENIED
        if mode is FlightMode.OFFBOARD and not self._stream_alive(wall):
            self.text(SEV_CRITICAL, "Switching to OFFBOARD denied: no setpoint stream")
            return MAV_RESULT_TEMPORARILY_REJECTED
        if mode is self.mode:
            return MAV_RESULT_ACCEPTED
        if mode is FlightMode.TAKEOFF:
            return self.takeoff(t, None) if self.armed else self._just_set(mode)
        if mode is FlightMode.LAND:
            return self.land(t) if self.armed else self._just_set(mode)
        if mode is FlightMode.RTL:
            return self.rtl(t) if self.armed else self._just_set(mode)
        if mode is FlightMode.MISSION:
            return self.start_mission(t, self.current_seq)
        self.mode = mode
        if mode is FlightMode.HOLD:
            self._run_hold(t)
        else:
            self.offboard.fly_again()
        return MAV_RESULT_ACCEPTED

    def reposition(self, t: float, point_m: FloatArray) -> int:
        """MAV_CMD_DO_REPOSITION: fly to a point and hold there (in AUTO.LOITER)."""
        if not self.armed or self.landed_state == LANDED_ON_GROUND or self.crashed:
            return MAV_RESULT_DENIED
        if not self.fence.allows(point_m, "Reposition denied"):
            return MAV_RESULT_DENIED
        self.mode = FlightMode.HOLD
        start = self.plan.start_point(t, self._p)
        cruise, accel = self.tasks.cruise_mps(), self.tasks.accel_mps2()
        self.plan.replace(goto_or_hold(start, point_m, cruise, accel, t, None))
        return MAV_RESULT_ACCEPTED

    def _just_set(self, mode: FlightMode) -> int:
        self.mode = mode
        return MAV_RESULT_ACCEPTED

    # -- missions (executed by self.auto_mission) ------------------------------------------
    def set_mission(self, t: float, items: list[MissionItem]) -> None:
        """A complete, accepted upload replaces the mission (current item back to 0)."""
        self.auto_mission.replace(t, items)

    def start_mission(self, t: float, first: int) -> int:
        """MISSION_START (or DO_SET_MODE AUTO.MISSION) from item ``first``."""
        return self.auto_mission.start(t, first)

    def set_current(self, t: float, seq: int) -> bool:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT; False when seq is out of range."""
        return self.auto_mission.set_current(t, seq)

    def clear_mission(self, t: float) -> None:
        """MISSION_CLEAR_ALL: a vehicle flying the mission switches to hold."""
        self.auto_mission.clear(t)

    # -- offboard (setpoints kept by self.offboard) ----------------------------------------
    def offboard_setpoint(
        self, wall: float, pos_m: FloatArray | None, vel_mps: FloatArray | None
    ) -> None:
        """A valid SET_POSITION_TARGET_* (already checked): keeps the stream alive; one
        outside the geofence is not flown (the last accepted one still is)."""
        if not self.fence.allows_setpoint(wall, pos_m):
            self.offboard.keep_alive(wall)
            return
        self.offboard.receive(wall, pos_m, vel_mps)

    def _stream_alive(self, wall: float) -> bool:
        return self.offboard.alive(wall, self.params.get("COM_OF_LOSS_T"))

    def _offboard_tick(self, t: float, wall: float) -> None:
        if not self._stream_alive(wall):
            self.text(SEV_WARNING, "Offboard setpoints lost: holding position")
            self.enter_hold(t)
            return
        if not self.offboard.pending or not self.armed:
            return
        in_air = self.landed_state != LANDED_ON_GROUND
        start = self.plan.start_point(t, self._p) if in_air else self._p.copy()
        cruise, accel = self.tasks.cruise_mps(), self.tasks.accel_mps2()
        self.plan.replace(self.offboard.take_task(start, t, cruise, accel))

    # -- the loop --------------------------------------------------------------------------
    def control(
        self, t: float, wall: float, x: FloatArray, n: int, dt_s: float
    ) -> FloatArray | None:
        """The NMPC reference (n, 8) for this tick, or None when the motors are idle."""
        self._p = x[0:3].copy()
        self.fence.tick(t, x)
        if self.mode is FlightMode.OFFBOARD and not self.crashed:
            self._offboard_tick(t, wall)
        task = self.plan.task
        if task is not None and self.armed and not self.crashed:
            landed = self.landed_state == LANDED_ON_GROUND
            if task.done(t, self._p, landed) and not task.wants_ground:
                self.plan.next(t, task.position_at(t))
        task = self.plan.task
        if not self.flying or task is None:
            return None
        return task.horizon(t, n, dt_s)

    def after_step(self, t: float, x: FloatArray, wall: float) -> None:
        """Landing / take-off detection and auto-disarm after the plant step (see
        :mod:`sitl_sim.autopilot.land_detector`)."""
        self._p = x[0:3].copy()
        if self.crashed:
            return
        height = float(x[2]) - self.ground_here_m()
        speed = float(np.linalg.norm(x[3:6]))
        if not self.armed:  # e.g. force-disarmed in flight: it falls until it rests
            if touching(height, speed):
                self.landed_state = LANDED_ON_GROUND
            return
        detector = self.land_detector
        if self.landed_state == LANDED_ON_GROUND:
            if detector.took_off(self.flying, height):
                self.landed_state = LANDED_TAKEOFF
            elif detector.idle_too_long(t, wall, self.flying):
                self._disarm(t, "Auto-disarmed on the ground")
            return
        wants_ground = self.plan.task is not None and self.plan.task.wants_ground
        if detector.touched_down(t, height, speed, wants_ground):
            self._touch_down(t)
        if self.landed_state != LANDED_ON_GROUND:
            self.landed_state = LANDED_LANDING if wants_ground else LANDED_IN_AIR

    def _touch_down(self, t: float) -> None:
        self.landed_state = LANDED_ON_GROUND
        self.text(SEV_INFO, "Landing detected")
        task = self.plan.task
        if task is not None:
            self.plan.next(t, task.position_at(t))
        if self.plan.task is task:
            self.plan.task = None

    def crash(self, t: float, what: str) -> None:
        """The body touched an occupied voxel: the vehicle stops for good."""
        if self.crashed:
            return
        self.crashed = True
        self.armed = False
        self.plan.replace(None)
        self.text(SEV_EMERGENCY, f"Crash: {what}")
