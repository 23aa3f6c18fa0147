"""Per-vehicle missions from planned paths: take off, fly the simplified waypoints, land.

Item 0 is NAV_TAKEOFF straight above the start (start z + takeoff_alt); then the planner's
simplified waypoints after the start voxel, in MAV_FRAME_GLOBAL_INT (degE7, altitude AMSL =
origin altitude + z), the last one replaced by the exact goal position (the planner's ends at
the goal voxel's centre); then NAV_LAND at the goal.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

from gcs.core.items import (
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MissionItem,
)
from gcs.frames import GeoOrigin, degE7
from gcs.mission import FlightSpec, Vec3
from gcs.plan_types import PathPlan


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
        """Seq of the landing item."""
        return len(self.items) - 1


def _global_item(seq: int, command: int, p_world_m: Vec3, geo: GeoOrigin) -> MissionItem:
    lat, lon, alt = geo.world_to_global(p_world_m)  # type: ignore[arg-type]
    return MissionItem(
        seq=seq,
        command=command,
        frame=MAV_FRAME_GLOBAL_INT,
        lat_e7=degE7(lat),
        lon_e7=degE7(lon),
        alt_m=alt,
        current=seq == 0,
    )


def build_vehicle_mission(
    path: PathPlan, start_m: Vec3, goal_m: Vec3, flight: FlightSpec, geo: GeoOrigin
) -> VehicleMission:
    """The uploadable mission for one agent's planned path."""
    takeoff_m = (start_m[0], start_m[1], start_m[2] + flight.takeoff_alt_m)
    route: list[Vec3] = [takeoff_m, *path.waypoints_m[1:-1], goal_m]
    items = [_global_item(0, MAV_CMD_NAV_TAKEOFF, takeoff_m, geo)]
    items += [_global_item(seq, MAV_CMD_NAV_WAYPOINT, p, geo) for seq, p in enumerate(route[1:], 1)]
    goal_seq = len(items) - 1
    items.append(_global_item(goal_seq + 1, MAV_CMD_NAV_LAND, goal_m, geo))
    route.append(goal_m)
    return VehicleMission(path.agent, path.goal, tuple(items), tuple(route), goal_seq, goal_m)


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

    route: list[Vec3] = []
    for it in items:
        relative = it.frame in (MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
        z_m = geo.mavlink_alt_to_world_z(it.alt_m, relative, home_z_m)
        p = geo.global_to_world(from_degE7(it.lat_e7), from_degE7(it.lon_e7), geo.alt_m + z_m)
        route.append((float(p[0]), float(p[1]), float(p[2])))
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
    if not airborne:
        return build_vehicle_mission(path, p_now_m, goal_m, flight, geo)
    route: list[Vec3] = [*path.waypoints_m[1:-1], goal_m]
    items = [_global_item(seq, MAV_CMD_NAV_WAYPOINT, p, geo) for seq, p in enumerate(route)]
    goal_seq = len(items) - 1
    items.append(_global_item(goal_seq + 1, MAV_CMD_NAV_LAND, goal_m, geo))
    route.append(goal_m)
    return VehicleMission(path.agent, path.goal, tuple(items), tuple(route), goal_seq, goal_m)
