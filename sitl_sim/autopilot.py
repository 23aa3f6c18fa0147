"""PX4-like flight logic of one vehicle: arming, modes, take-off, land, RTL, hold, missions,
offboard and crashes. Pure: no sockets and no MAVLink, only numbers in and events out.

Each control tick the vehicle calls ``control(t, wall, x)`` for the NMPC reference (None:
motors idle) and, after the plant has moved, ``after_step(t, x)``. Commands return a
MAV_RESULT. Things the outside must report (STATUSTEXT, MISSION_ITEM_REACHED, MISSION_CURRENT)
are queued in ``events``. Times: ``t`` is simulated seconds, ``wall`` is time.monotonic().
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable

import numpy as np

from gcs.frames import GeoOrigin
from sitl_sim.autopilot_codes import (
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
from sitl_sim.ground import GroundModel
from sitl_sim.guidance import Descend, Hold, HoldFor, Task, goto_or_hold
from sitl_sim.mission_items import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MissionItem,
    item_altitude_world_z,
    item_world_point,
)
from sitl_sim.modes import FlightMode
from sitl_sim.offboard import OffboardStream
from sitl_sim.params import ParamStore
from sitl_sim.plant import FloatArray

LAND_DETECT_HEIGHT_M = 0.05
"""Height above ground under which a slow vehicle counts as touching down, m."""
LAND_DETECT_SPEED_MPS = 0.25
LAND_DETECT_TIME_S = 0.5
"""Touch-down must last this long before the vehicle counts as landed, s."""
TAKEOFF_DETECT_HEIGHT_M = 0.15
MIN_TAKEOFF_HEIGHT_M = 0.5
"""A take-off climbs at least this far above the ground, m."""
MAX_HOLD_S = 3600.0
"""Longest waypoint hold time honoured (NAV_WAYPOINT param1), s."""
LAND_XY_RADIUS_M = 0.1
"""A landing descends once the vehicle is this close to the landing point, m."""

TaskFactory = Callable[[FloatArray, float], Task]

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
        self.mission: list[MissionItem] = []
        self.current_seq = 0
        self.mission_finished = False
        self.events: list[Event] = []
        self._p = self.home_m.copy()
        self._task: Task | None = None
        self._queue: deque[TaskFactory] = deque()
        self._on_queue_done: Callable[[float], None] | None = None
        self._flew_since_arm = False
        self._idle_since: float | None = None
        self._touch_since: float | None = None
        self.offboard = OffboardStream()
        """The OFFBOARD setpoint stream."""
        self._speed_override: float | None = None

    # -- helpers ---------------------------------------------------------------------------
    def _param(self, name: str) -> float:
        return self.params.get(name)

    def _text(self, severity: int, text: str) -> None:
        self.events.append(Event("text", severity, text))

    @property
    def flying(self) -> bool:
        """True while the NMPC drives the motors."""
        if not self.armed or self.crashed or self._task is None:
            return False
        if self.landed_state != LANDED_ON_GROUND:
            return True
        ground = self.ground.height_m(float(self._p[0]), float(self._p[1]))
        return bool(self._task.target_m[2] > ground + LAND_DETECT_HEIGHT_M)

    def ground_here_m(self) -> float:
        """Ground height under the vehicle."""
        return self.ground.height_m(float(self._p[0]), float(self._p[1]))

    def _cruise(self) -> float:
        return self._speed_override or self._param("MPC_XY_CRUISE")

    def _accel(self) -> float:
        return self._param("MPC_ACC_HOR")

    def _radius(self) -> float:
        return self._param("NAV_ACC_RAD")

    def _start_point(self, t: float) -> FloatArray:
        return self._task.position_at(t) if self._task is not None else self._p.copy()

    def _run(
        self, t: float, factories: list[TaskFactory], then: Callable[[float], None] | None
    ) -> None:
        """Replace the current plan by a sequence of tasks, starting where the vehicle is."""
        self._queue = deque(factories)
        self._on_queue_done = then
        self._task = None
        self._next_task(t, self._p.copy())

    def _next_task(self, t: float, start: FloatArray) -> None:
        if self._queue:
            self._task = self._queue.popleft()(start, t)
            return
        done, self._on_queue_done = self._on_queue_done, None
        if done is not None:
            done(t)

    # -- task factories --------------------------------------------------------------------
    def _climb(self, z_m: float) -> TaskFactory:
        def make(start: FloatArray, t: float) -> Task:
            target = start.copy()
            target[2] = max(z_m, self.ground_here_m() + MIN_TAKEOFF_HEIGHT_M)
            speed = self._param("MPC_TKO_SPEED")
            return goto_or_hold(start, target, speed, self._accel(), t, self._radius())

        return make

    def _goto(self, point_m: FloatArray, radius_m: float | None = None) -> TaskFactory:
        def make(start: FloatArray, t: float) -> Task:
            r = radius_m if radius_m is not None else self._radius()
            return goto_or_hold(start, point_m, self._cruise(), self._accel(), t, r)

        return make

    def _goto_xy(self, xy_m: tuple[float, float], radius_m: float | None = None) -> TaskFactory:
        def make(start: FloatArray, t: float) -> Task:
            target = np.array([xy_m[0], xy_m[1], start[2]])
            r = radius_m if radius_m is not None else self._radius()
            return goto_or_hold(start, target, self._cruise(), self._accel(), t, r)

        return make

    def _descend(self) -> TaskFactory:
        def make(start: FloatArray, t: float) -> Task:
            ground = self.ground.height_m(float(start[0]), float(start[1]))
            return Descend(start, ground, self._param("MPC_LAND_SPEED"), self._accel(), t)

        return make

    def _hold_for(self, point_m: FloatArray, duration_s: float) -> TaskFactory:
        return lambda start, t: HoldFor(point_m, t, duration_s)

    def _hold(self) -> TaskFactory:
        return lambda start, t: Hold(start)

    # -- commands --------------------------------------------------------------------------
    def arm(self, t: float) -> int:
        """MAV_CMD_COMPONENT_ARM_DISARM param1 = 1."""
        if self.armed:
            return MAV_RESULT_ACCEPTED
        reason = self._prearm_failure()
        if reason is not None:
            self._text(SEV_CRITICAL, f"Arming denied: {reason}")
            return MAV_RESULT_DENIED if self.crashed else MAV_RESULT_TEMPORARILY_REJECTED
        self.armed = True
        self.home_m = self._p.copy()
        self._flew_since_arm = False
        self._idle_since = None
        self._text(SEV_INFO, "Armed by external command")
        if self.mode is FlightMode.MISSION:
            self._start_item(t)
        elif self.mode is FlightMode.TAKEOFF:
            self.takeoff(t, None)
        elif self.mode is FlightMode.HOLD:
            self._run(t, [self._hold()], None)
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
            self._text(SEV_CRITICAL, "Disarming denied: not landed")
            return MAV_RESULT_DENIED
        self._disarm(t, "Disarmed by external command")
        return MAV_RESULT_ACCEPTED

    def _disarm(self, t: float, why: str) -> None:
        self.armed = False
        self._task = None
        self._queue.clear()
        self._on_queue_done = None
        self._text(SEV_INFO, why)

    def takeoff(self, t: float, alt_world_z: float | None) -> int:
        """MAV_CMD_NAV_TAKEOFF: climb to an altitude (None: MIS_TAKEOFF_ALT above home)."""
        if not self.armed or self.crashed:
            self._text(SEV_CRITICAL, "Takeoff denied: disarmed")
            return MAV_RESULT_DENIED
        z = alt_world_z if alt_world_z is not None else self._default_takeoff_z()
        self.mode = FlightMode.TAKEOFF
        self._run(t, [self._climb(z)], self._hold_at_target)
        return MAV_RESULT_ACCEPTED

    def _default_takeoff_z(self) -> float:
        return float(self.home_m[2]) + self._param("MIS_TAKEOFF_ALT")

    def _enter_hold(self, t: float) -> None:
        self.mode = FlightMode.HOLD
        self._run(t, [self._hold()], None)

    def _hold_at_target(self, t: float) -> None:
        """After a take-off: hold at its target (reached within NAV_ACC_RAD), in AUTO.LOITER."""
        self.mode = FlightMode.HOLD
        self._hold_finished_task()

    def _hold_finished_task(self) -> None:
        target = self._task.target_m if self._task is not None else self._p
        self._queue.clear()
        self._on_queue_done = None
        self._task = Hold(target)

    def land(self, t: float) -> int:
        """MAV_CMD_NAV_LAND: descend where the vehicle is."""
        if not self.armed or self.landed_state == LANDED_ON_GROUND:
            return MAV_RESULT_DENIED
        self.mode = FlightMode.LAND
        self._run(t, [self._descend()], None)
        return MAV_RESULT_ACCEPTED

    def rtl(self, t: float) -> int:
        """MAV_CMD_NAV_RETURN_TO_LAUNCH: climb, fly home, land."""
        if not self.armed or self.landed_state == LANDED_ON_GROUND:
            return MAV_RESULT_DENIED
        self.mode = FlightMode.RTL
        self._run(t, self._rtl_tasks(), None)
        return MAV_RESULT_ACCEPTED

    def _rtl_tasks(self) -> list[TaskFactory]:
        return_z = max(float(self._p[2]), float(self.home_m[2]) + self._param("RTL_RETURN_ALT"))
        home_xy = (float(self.home_m[0]), float(self.home_m[1]))
        return [
            self._climb(return_z),
            self._goto_xy(home_xy, LAND_XY_RADIUS_M),
            self._descend(),
        ]

    def set_mode(self, t: float, wall: float, mode: FlightMode) -> int:
        """DO_SET_MODE to one of the supported PX4 modes."""
        if self.crashed:
            return MAV_RESULT_DENIED
        if mode is FlightMode.OFFBOARD and not self._stream_alive(wall):
            self._text(SEV_CRITICAL, "Switching to OFFBOARD denied: no setpoint stream")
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
            self._run(t, [self._hold()], None)
        else:
            self.offboard.fly_again()
        return MAV_RESULT_ACCEPTED

    def reposition(self, t: float, point_m: FloatArray) -> int:
        """MAV_CMD_DO_REPOSITION: fly to a point and hold there (in AUTO.LOITER)."""
        if not self.armed or self.landed_state == LANDED_ON_GROUND or self.crashed:
            return MAV_RESULT_DENIED
        self.mode = FlightMode.HOLD
        self._queue.clear()
        self._on_queue_done = None
        start = self._start_point(t)
        self._task = goto_or_hold(start, point_m, self._cruise(), self._accel(), t, None)
        return MAV_RESULT_ACCEPTED

    def _just_set(self, mode: FlightMode) -> int:
        self.mode = mode
        return MAV_RESULT_ACCEPTED

    # -- missions --------------------------------------------------------------------------
    def set_mission(self, t: float, items: list[MissionItem]) -> None:
        """A complete, accepted upload replaces the mission (current item back to 0)."""
        self.mission = list(items)
        self.current_seq = 0
        self.mission_finished = False
        self.events.append(Event("current", 0))
        if self.mode is FlightMode.MISSION and self.armed:
            if self.mission:
                self._start_item(t)
            else:
                self._enter_hold(t)

    def start_mission(self, t: float, first: int) -> int:
        """MISSION_START (or DO_SET_MODE AUTO.MISSION) from item ``first``."""
        if not self.mission:
            self._text(SEV_CRITICAL, "Mission start denied: no mission")
            return MAV_RESULT_DENIED
        if not 0 <= first < len(self.mission):
            return MAV_RESULT_DENIED
        if self.mission_finished and first == self.current_seq:
            first = 0
        self.mode = FlightMode.MISSION
        self._set_current(first)
        if self.armed:
            self._start_item(t)
        return MAV_RESULT_ACCEPTED

    def set_current(self, t: float, seq: int) -> bool:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT; False when seq is out of range."""
        if not 0 <= seq < len(self.mission):
            return False
        self._set_current(seq)
        if self.mode is FlightMode.MISSION and self.armed:
            self._start_item(t)
        return True

    def _set_current(self, seq: int) -> None:
        self.current_seq = seq
        self.mission_finished = False
        self.events.append(Event("current", seq))

    def _start_item(self, t: float) -> None:
        if self.current_seq >= len(self.mission):
            self._finish_mission(t)
            return
        item = self.mission[self.current_seq]
        factories = self._item_tasks(item)
        if factories is None:
            self._item_done(t)
            return
        if self._task is not None and self.mode is FlightMode.MISSION:
            self._queue = deque(factories)
            self._on_queue_done = self._item_done
            start = self._task.position_at(t)
            self._task = None
            self._next_task(t, start)
        else:
            self._run(t, factories, self._item_done)

    def _item_tasks(self, item: MissionItem) -> list[TaskFactory] | None:
        if item.command == MAV_CMD_DO_CHANGE_SPEED:
            if math.isfinite(item.param2) and item.param2 > 0:
                self._speed_override = float(item.param2)
            return None
        if item.command == MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self._rtl_tasks()
        if item.command == MAV_CMD_NAV_TAKEOFF:
            if self.landed_state != LANDED_ON_GROUND:
                return None  # already flying (e.g. a mission replaced in flight): done
            z = item_altitude_world_z(item, self.origin, self.home_m)
            return [self._climb(z if math.isfinite(z) else self._default_takeoff_z())]
        point = item_world_point(item, self.origin, self.home_m, self._p)
        if item.command == MAV_CMD_NAV_LAND:
            xy = (float(point[0]), float(point[1]))
            return [self._goto_xy(xy, LAND_XY_RADIUS_M), self._descend()]
        radius = item.param2 if math.isfinite(item.param2) and item.param2 > 0 else None
        tasks = [self._goto(point, radius)]
        if self.landed_state == LANDED_ON_GROUND:  # PX4 takes off vertically first
            tasks.insert(0, self._climb(float(point[2])))
        hold_s = item.param1
        if math.isfinite(hold_s) and 0.0 < hold_s <= MAX_HOLD_S:  # param1: hold time, s
            tasks.append(self._hold_for(point, hold_s))
        return tasks

    def _item_done(self, t: float) -> None:
        seq = self.current_seq
        self.events.append(Event("reached", seq))
        item = self.mission[seq] if seq < len(self.mission) else None
        if item is not None and not item.autocontinue:
            self._hold_finished_task()
            return
        if seq + 1 >= len(self.mission):
            self._finish_mission(t)
            return
        self._set_current(seq + 1)
        self._start_item(t)

    def _finish_mission(self, t: float) -> None:
        self.mission_finished = True
        self._text(SEV_INFO, "Mission finished")
        if self.landed_state != LANDED_ON_GROUND:
            self._hold_finished_task()  # at the last waypoint, not where it was reached
        else:
            self._task = None

    def clear_mission(self, t: float) -> None:
        """MISSION_CLEAR_ALL: a vehicle flying the mission switches to hold."""
        self.mission = []
        self.current_seq = 0
        self.events.append(Event("current", 0))
        if self.mode is FlightMode.MISSION:
            self.mode = FlightMode.HOLD
            if self.armed:
                self._run(t, [self._hold()], None)

    # -- offboard (setpoints kept by self.offboard) ----------------------------------------
    def offboard_setpoint(
        self, wall: float, pos_m: FloatArray | None, vel_mps: FloatArray | None
    ) -> None:
        """A valid SET_POSITION_TARGET_* (already checked): keeps the stream alive."""
        self.offboard.receive(wall, pos_m, vel_mps)

    def _stream_alive(self, wall: float) -> bool:
        return self.offboard.alive(wall, self._param("COM_OF_LOSS_T"))

    def _offboard_tick(self, t: float, wall: float) -> None:
        if not self._stream_alive(wall):
            self._text(SEV_WARNING, "Offboard setpoints lost: holding position")
            self._enter_hold(t)
            return
        if not self.offboard.pending or not self.armed:
            return
        start = self._start_point(t) if self.landed_state != LANDED_ON_GROUND else self._p.copy()
        task = self.offboard.take_task(start, t, self._cruise(), self._accel())
        self._queue.clear()
        self._on_queue_done = None
        self._task = task

    # -- the loop --------------------------------------------------------------------------
    def control(
        self, t: float, wall: float, x: FloatArray, n: int, dt_s: float
    ) -> FloatArray | None:
        """The NMPC reference (n, 8) for this tick, or None when the motors are idle."""
        self._p = x[0:3].copy()
        if self.mode is FlightMode.OFFBOARD and not self.crashed:
            self._offboard_tick(t, wall)
        if self._task is not None and self.armed and not self.crashed:
            landed = self.landed_state == LANDED_ON_GROUND
            if self._task.done(t, self._p, landed) and not self._task.wants_ground:
                self._next_task(t, self._task.position_at(t))
        if not self.flying or self._task is None:
            return None
        return self._task.horizon(t, n, dt_s)

    def after_step(self, t: float, x: FloatArray, wall: float) -> None:
        """Landing / take-off detection and auto-disarm after the plant step.

        Auto-disarm on the ground: COM_DISARM_LAND simulated seconds after a landing, or
        COM_DISARM_PRFLT WALL seconds after arming without taking off (an operator's or a
        link's delay, which --speed must not shorten)."""
        self._p = x[0:3].copy()
        if self.crashed:
            return
        height = float(x[2]) - self.ground_here_m()
        speed = float(np.linalg.norm(x[3:6]))
        if not self.armed:  # e.g. force-disarmed in flight: it falls until it rests
            if height < LAND_DETECT_HEIGHT_M and speed < LAND_DETECT_SPEED_MPS:
                self.landed_state = LANDED_ON_GROUND
            return
        if self.landed_state == LANDED_ON_GROUND:
            self._on_ground(t, wall, height)
            return
        wants_ground = self._task is not None and self._task.wants_ground
        touching = height < LAND_DETECT_HEIGHT_M and speed < LAND_DETECT_SPEED_MPS
        if touching and wants_ground:
            self._touch_since = t if self._touch_since is None else self._touch_since
            if t - self._touch_since >= LAND_DETECT_TIME_S:
                self._touch_down(t)
        else:
            self._touch_since = None
        if self.landed_state != LANDED_ON_GROUND:
            self.landed_state = LANDED_LANDING if wants_ground else LANDED_IN_AIR

    def _on_ground(self, t: float, wall: float, height: float) -> None:
        if self.flying and height > TAKEOFF_DETECT_HEIGHT_M:
            self.landed_state = LANDED_TAKEOFF
            self._flew_since_arm = True
            self._idle_since = None
            return
        if self.flying:
            self._idle_since = None
            return
        now = t if self._flew_since_arm else wall
        self._idle_since = now if self._idle_since is None else self._idle_since
        limit = self._param("COM_DISARM_LAND" if self._flew_since_arm else "COM_DISARM_PRFLT")
        if limit >= 0 and now - self._idle_since >= limit:
            self._disarm(t, "Auto-disarmed on the ground")

    def _touch_down(self, t: float) -> None:
        self.landed_state = LANDED_ON_GROUND
        self._touch_since = None
        self._idle_since = t
        self._text(SEV_INFO, "Landing detected")
        task = self._task
        if task is not None:
            self._next_task(t, task.position_at(t))
        if self._task is task:
            self._task = None

    def crash(self, t: float, what: str) -> None:
        """The body touched an occupied voxel: the vehicle stops for good."""
        if self.crashed:
            return
        self.crashed = True
        self.armed = False
        self._task = None
        self._queue.clear()
        self._text(SEV_EMERGENCY, f"Crash: {what}")

    @property
    def in_air(self) -> bool:
        """True unless landed."""
        return self.landed_state != LANDED_ON_GROUND
