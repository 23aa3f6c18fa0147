"""AUTO.MISSION execution, PX4's way: the stored mission, its current item, and each item
turned into flight tasks (delays, take-off, waypoints with hold times and acceptance radii,
speed changes, land, RTL), reporting MISSION_CURRENT and MISSION_ITEM_REACHED as events.

NAV_DELAY (PX4 semantics): param1 seconds of waiting before the next item, where the vehicle
is: on the ground it stays there with its motors idle (a start delay before the take-off),
in the air it holds. PX4's time-of-day form (param1 < 0, param2..4 hour, minute, second) is
not simulated: it waits 0 s. On the ground the wait counts against COM_DISARM_PRFLT as on
PX4 (a vehicle armed that long without taking off disarms): give a delay on the ground only
while it fits in that timeout (or raise the parameter).

It flies through its host, the autopilot (:class:`MissionHost`): mode, arming state, plan.
"""

from __future__ import annotations

import math
from typing import Protocol

from gcs.frames import GeoOrigin
from sitl_sim.autopilot.codes import (
    LANDED_ON_GROUND,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    SEV_CRITICAL,
    SEV_INFO,
    Event,
)
from sitl_sim.autopilot.flight_tasks import FlightTasks, TaskFactory
from sitl_sim.autopilot.mission_items import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_DELAY,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MissionItem,
    item_altitude_world_z,
    item_world_point,
)
from sitl_sim.autopilot.modes import FlightMode
from sitl_sim.autopilot.task_plan import TaskPlan
from sitl_sim.dynamics.plant import FloatArray

MAX_HOLD_S = 3600.0
"""Longest waypoint hold time honoured (NAV_WAYPOINT param1), s."""
TAKEOFF_DONE_BELOW_M = 0.1
"""A take-off item found in the air counts as done this close below its altitude, m."""


class MissionHost(Protocol):
    """What mission execution needs from the autopilot that owns it."""

    mode: FlightMode
    armed: bool
    landed_state: int
    events: list[Event]
    origin: GeoOrigin
    home_m: FloatArray
    plan: TaskPlan
    tasks: FlightTasks

    @property
    def position_m(self) -> FloatArray:
        """The vehicle's world position at the last tick, m."""
        ...

    def default_takeoff_z(self) -> float:
        """World z of a take-off without an altitude, m."""
        ...

    def enter_hold(self, t: float) -> None:
        """Switch to AUTO.LOITER and hold where the vehicle is."""
        ...

    def text(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT."""
        ...


class AutoMission:
    """The mission of one vehicle and its execution in AUTO.MISSION."""

    def __init__(self, host: MissionHost) -> None:
        self._host = host
        self.items: list[MissionItem] = []
        self.current_seq = 0
        self.finished = False

    def replace(self, t: float, items: list[MissionItem]) -> None:
        """A complete, accepted upload replaces the mission (current item back to 0)."""
        h = self._host
        self.items = list(items)
        self.current_seq = 0
        self.finished = False
        h.events.append(Event("current", 0))
        if h.mode is FlightMode.MISSION and h.armed:
            if self.items:
                self.start_item(t)
            else:
                h.enter_hold(t)

    def start(self, t: float, first: int) -> int:
        """MISSION_START (or DO_SET_MODE AUTO.MISSION) from item ``first``."""
        h = self._host
        if not self.items:
            h.text(SEV_CRITICAL, "Mission start denied: no mission")
            return MAV_RESULT_DENIED
        if not 0 <= first < len(self.items):
            return MAV_RESULT_DENIED
        if self.finished and first == self.current_seq:
            first = 0
        h.mode = FlightMode.MISSION
        self._set_current(first)
        if h.armed:
            self.start_item(t)
        return MAV_RESULT_ACCEPTED

    def set_current(self, t: float, seq: int) -> bool:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT; False when seq is out of range."""
        if not 0 <= seq < len(self.items):
            return False
        self._set_current(seq)
        if self._host.mode is FlightMode.MISSION and self._host.armed:
            self.start_item(t)
        return True

    def clear(self, t: float) -> None:
        """MISSION_CLEAR_ALL: a vehicle flying the mission switches to hold."""
        h = self._host
        self.items = []
        self.current_seq = 0
        h.events.append(Event("current", 0))
        if h.mode is FlightMode.MISSION:
            h.mode = FlightMode.HOLD
            if h.armed:
                h.plan.run(t, h.position_m.copy(), [h.tasks.hold()], None)

    def start_item(self, t: float) -> None:
        """Fly the current item (from where the vehicle flies now, when already in mission)."""
        h = self._host
        if self.current_seq >= len(self.items):
            self._finish(t)
            return
        factories = self._item_tasks(self.items[self.current_seq])
        if factories is None:
            self._item_done(t)
            return
        task = h.plan.task  # already flying the mission: the next item starts where it is
        in_mission = task is not None and h.mode is FlightMode.MISSION
        start = task.position_at(t) if task is not None and in_mission else h.position_m.copy()
        h.plan.run(t, start, factories, self._item_done)

    def _set_current(self, seq: int) -> None:
        self.current_seq = seq
        self.finished = False
        self._host.events.append(Event("current", seq))

    def _item_tasks(self, item: MissionItem) -> list[TaskFactory] | None:
        """The tasks of one item; None for an item done at once (e.g. a speed change)."""
        h = self._host
        if item.command == MAV_CMD_DO_CHANGE_SPEED:
            if math.isfinite(item.param2) and item.param2 > 0:
                h.tasks.speed_override_mps = float(item.param2)
            return None
        if item.command == MAV_CMD_NAV_DELAY:
            delay_s = item.param1 if math.isfinite(item.param1) else 0.0
            if delay_s <= 0.0:
                return None
            here = h.position_m.copy() if h.landed_state == LANDED_ON_GROUND else None
            return [h.tasks.hold_for_here(min(delay_s, MAX_HOLD_S), here)]
        if item.command == MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return h.tasks.return_to_launch(h.position_m, h.home_m)
        if item.command == MAV_CMD_NAV_TAKEOFF:
            z = item_altitude_world_z(item, h.origin, h.home_m)
            z = z if math.isfinite(z) else h.default_takeoff_z()
            if h.landed_state != LANDED_ON_GROUND and h.position_m[2] >= z - TAKEOFF_DONE_BELOW_M:
                return None  # already flying at its height (a mission replaced in flight): done
            return [h.tasks.climb(z)]  # PX4: in the air but lower, it climbs to the item first
        point = item_world_point(item, h.origin, h.home_m, h.position_m)
        if item.command == MAV_CMD_NAV_LAND:
            return h.tasks.land_at((float(point[0]), float(point[1])))
        radius = item.param2 if math.isfinite(item.param2) and item.param2 > 0 else None
        tasks = [h.tasks.goto(point, radius)]
        if h.landed_state == LANDED_ON_GROUND:  # PX4 takes off vertically first
            tasks.insert(0, h.tasks.climb(float(point[2])))
        hold_s = item.param1
        if math.isfinite(hold_s) and 0.0 < hold_s <= MAX_HOLD_S:  # param1: hold time, s
            tasks.append(h.tasks.hold_for(point, hold_s))
        return tasks

    def _item_done(self, t: float) -> None:
        seq = self.current_seq
        self._host.events.append(Event("reached", seq))
        item = self.items[seq] if seq < len(self.items) else None
        if item is not None and not item.autocontinue:
            self._host.plan.hold_at_target(self._host.position_m)
            return
        if seq + 1 >= len(self.items):
            self._finish(t)
            return
        self._set_current(seq + 1)
        self.start_item(t)

    def _finish(self, t: float) -> None:
        h = self._host
        self.finished = True
        h.text(SEV_INFO, "Mission finished")
        if h.landed_state != LANDED_ON_GROUND:
            h.plan.hold_at_target(h.position_m)  # at the last waypoint, not where it was reached
        else:
            h.plan.task = None
