"""Per-vehicle missions from planned paths: wait, take off, fly the waypoints, land or hover.

The items are made from the path's legs (:func:`gcs.planning.deconflict.legs.path_legs`, the same
description the deconfliction predicts): NAV_DELAY with the schedule's start delay (only when
there is one: the vehicle waits on its pad), NAV_TAKEOFF straight above the start (start z +
takeoff_alt), DO_CHANGE_SPEED when the schedule sets a speed, then the planner's simplified
waypoints after the start voxel in MAV_FRAME_GLOBAL_INT (degE7, altitude AMSL = origin
altitude + z) with the schedule's hold times in param1, the last one replaced by the exact
goal position (the planner's ends at the goal voxel's centre); then NAV_LAND at the goal, or
nothing with ``at_goal = "hover"`` (the vehicle holds at its goal).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

from gcs.frames import GeoOrigin, degE7
from gcs.mission.items import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_DELAY,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_MISSION,
    MissionItem,
)
from gcs.mission.spec import FlightSpec, Vec3
from gcs.planning.deconflict.legs import path_legs
from gcs.planning.deconflict.predict import FlightLegs
from gcs.planning.plan_types import PathPlan


@dataclass(frozen=True)
class VehicleMission:
    """The mission of one vehicle, and the route it follows in world metres."""

    agent: str
    goal: str
    items: tuple[MissionItem, ...]
    route_m: tuple[Vec3, ...]
    """World position of every item's target, by seq (land: the goal's xy at the goal z)."""
    goal_seq: int
    """Seq of the waypoint at the goal."""
    goal_m: Vec3

    @property
    def land_seq(self) -> int:
        """Seq of the landing item (the goal's with a hover at the goal)."""
        return len(self.items) - 1


def _global_item(
    seq: int, command: int, p_world_m: Vec3, geo: GeoOrigin, hold_s: float = 0.0
) -> MissionItem:
    lat, lon, alt = geo.world_to_global(p_world_m)  # type: ignore[arg-type]
    return MissionItem(
        seq=seq,
        command=command,
        frame=MAV_FRAME_GLOBAL_INT,
        params=(hold_s, 0.0, 0.0, 0.0),
        lat_e7=degE7(lat),
        lon_e7=degE7(lon),
        alt_m=alt,
        current=seq == 0,
    )


def _plain_item(seq: int, command: int, params: tuple[float, float, float, float]) -> MissionItem:
    """An item without a position (NAV_DELAY, DO_CHANGE_SPEED), MAV_FRAME_MISSION."""
    return MissionItem(seq, command, MAV_FRAME_MISSION, params, current=seq == 0)


def mission_from_legs(legs: FlightLegs, goal: str, geo: GeoOrigin) -> VehicleMission:
    """The uploadable mission that flies these legs (see the module docstring)."""
    items: list[MissionItem] = []
    route: list[Vec3] = []
    here = legs.start_m
    if legs.start_delay_s > 0:  # PX4 NAV_DELAY: param1 seconds, param2..4 -1 (no time of day)
        items.append(_plain_item(0, MAV_CMD_NAV_DELAY, (legs.start_delay_s, -1.0, -1.0, -1.0)))
        route.append(here)
    if legs.takeoff_z_m is not None:
        here = (here[0], here[1], legs.takeoff_z_m)
        items.append(_global_item(len(items), MAV_CMD_NAV_TAKEOFF, here, geo))
        route.append(here)
    if legs.speed_mps is not None:  # param1 1 = ground speed, param2 the speed, param3 -1
        params = (1.0, legs.speed_mps, -1.0, 0.0)
        items.append(_plain_item(len(items), MAV_CMD_DO_CHANGE_SPEED, params))
        route.append(here)
    for k, p in enumerate(legs.waypoints_m):
        items.append(_global_item(len(items), MAV_CMD_NAV_WAYPOINT, p, geo, legs.hold_at(k)))
        route.append(p)
    goal_seq = len(items) - 1
    goal_m = legs.waypoints_m[-1]
    if legs.lands:
        items.append(_global_item(goal_seq + 1, MAV_CMD_NAV_LAND, goal_m, geo))
        route.append(goal_m)
    return VehicleMission(legs.agent, goal, tuple(items), tuple(route), goal_seq, goal_m)


def build_vehicle_mission(
    path: PathPlan, start_m: Vec3, goal_m: Vec3, flight: FlightSpec, geo: GeoOrigin
) -> VehicleMission:
    """The uploadable mission for one agent's planned path (with its schedule, if any)."""
    return mission_from_legs(path_legs(path, start_m, goal_m, flight), path.goal, geo)


def route_length_m(route_m: tuple[Vec3, ...] | list[Vec3]) -> float:
    """Length of a polyline, metres."""
    return sum(math.dist(a, b) for a, b in itertools.pairwise(route_m))


def distance_to_go_m(mission: VehicleMission, p_world_m: Vec3 | None, seq: int) -> float:
    """Distance left to the goal: to the current item's target, then along the route."""
    goal_seq = mission.goal_seq
    if p_world_m is None or seq < 0:
        return route_length_m(mission.route_m[: goal_seq + 1])
    if seq > goal_seq:
        return math.dist(p_world_m, mission.goal_m)
    rest = route_length_m(mission.route_m[seq : goal_seq + 1])
    return math.dist(p_world_m, mission.route_m[seq]) + rest


def mission_from_items(
    agent: str, goal: str, items: tuple[MissionItem, ...], geo: GeoOrigin, home_z_m: float
) -> VehicleMission:
    """A VehicleMission for items read from a file: the goal is the last item before a land.

    Altitudes in relative frames are above home (the vehicle's launch pad at ``home_z_m``).
    """
    from gcs.frames import from_degE7

    placed: list[Vec3 | None] = []
    for it in items:
        if it.frame == MAV_FRAME_MISSION:  # NAV_DELAY, DO_CHANGE_SPEED: no position
            placed.append(None)
            continue
        relative = it.frame in (MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
        z_m = geo.mavlink_alt_to_world_z(it.alt_m, relative, home_z_m)
        p = geo.global_to_world(from_degE7(it.lat_e7), from_degE7(it.lon_e7), geo.alt_m + z_m)
        placed.append((float(p[0]), float(p[1]), float(p[2])))
    # an item without a position is where the vehicle is then: the point before it, or on the
    # pad under the first point (a wait before take-off)
    first = next((p for p in placed if p is not None), (0.0, 0.0, home_z_m))
    route: list[Vec3] = []
    for at in placed:
        here = at if at is not None else (route[-1] if route else (first[0], first[1], home_z_m))
        route.append(here)
    goal_seq = len(items) - 1
    if items[-1].command == MAV_CMD_NAV_LAND and len(items) > 1:
        goal_seq -= 1
    goal_m = route[goal_seq]
    if items[-1].command == MAV_CMD_NAV_LAND:
        route[-1] = goal_m
    return VehicleMission(agent, goal, items, tuple(route), goal_seq, goal_m)


def build_continuation_mission(
    path: PathPlan,
    p_now_m: Vec3,
    goal_m: Vec3,
    flight: FlightSpec,
    geo: GeoOrigin,
    *,
    airborne: bool,
) -> VehicleMission:
    """The mission of a re-assigned vehicle, from where it is now.

    In the air: the planned waypoints after the start voxel, the exact goal, land (no
    take-off: the vehicle goes on without landing in between). On the ground (a vehicle
    re-used after landing at its goal, or a spare one): take off above where it stands first.
    """
    legs = path_legs(path, p_now_m, goal_m, flight, airborne=airborne)
    return mission_from_legs(legs, path.goal, geo)
