"""The uploadable mission of every vehicle of a routes mission, and the stops it serves.

Each route's legs (:func:`gcs.routing.route_legs.route_legs`, deconflicted by
:func:`gcs.routing.route_deconflict.deconflict_routes`) become one mission
(:func:`gcs.core.mission_build.mission_from_legs`). The fleet core watches such a mission
like a one-to-one one whose goal is the route's end (back above the pad, or the last goal),
and :class:`gcs.core.route_service.RouteService` watches the stops on the way.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass

from gcs.core.mission_build import VehicleMission, mission_from_legs
from gcs.core.route_service import Stop
from gcs.mission.spec import Goal, Mission, Vec3
from gcs.planning.deconflict.schedule import land_z_m
from gcs.planning.world import VoxelWorld
from gcs.routing.mission_plan import RoutePlan
from gcs.routing.route_deconflict import RouteDeconfliction, deconflict_routes
from gcs.routing.route_legs import RouteLegs, route_legs

HOME = "home"
"""The end label of a route that returns to its start (``return = "start"``)."""


@dataclass(frozen=True)
class RouteMission:
    """One vehicle's route as it is flown."""

    mission: VehicleMission
    end: Goal
    """Where the route ends: the monitor's goal (``home``, or the last goal with ``stay``)."""
    stops: tuple[Stop, ...]


@dataclass(frozen=True)
class PlannedRoutes:
    """A routes mission planned for flight: the routes and their legs as flown (delays)."""

    plan: RoutePlan
    schedule: RouteDeconfliction


def plan_flown_routes(
    mission: Mission,
    world: VoxelWorld,
    progress: Callable[[float], None] | None = None,
    *,
    deconflict: bool = True,
    parked_m: Mapping[str, Vec3] | None = None,
    ends_m: Mapping[str, Vec3] | None = None,
    airborne: Collection[str] = (),
) -> PlannedRoutes:
    """Routes, their legs and the start delays that keep them apart (``deconflict=False``:
    predicted and checked only); ``parked_m``: vehicles that stay where they are;
    ``ends_m`` and ``airborne``: routes re-planned in the air (:func:`gcs.routing
    .mission_plan.plan_routes`). What ``gcs fly``, the console and re-routing all fly."""
    from gcs.routing.mission_plan import plan_routes

    plan = plan_routes(mission, world=world, progress=progress, ends_m=ends_m, airborne=airborne)
    legs = planned_route_legs(plan, mission, world)
    return PlannedRoutes(
        plan, deconflict_routes(legs, mission, enabled=deconflict, parked_m=parked_m)
    )


def planned_route_legs(
    plan: RoutePlan, mission: Mission, world: VoxelWorld
) -> dict[str, RouteLegs]:
    """Agent id -> the legs of its route (agents with an empty route on the ground are left
    out); a route that lands at its last goal lands on the ground under it, one that returns
    lands on its pad."""
    out: dict[str, RouteLegs] = {}
    for v, agent in enumerate(mission.agents):
        route = plan.solution.routes[v]
        land_z = plan.ends_m.get(agent.id, agent.start_m)[2]
        if route.stops and agent.return_to != "start":
            last = mission.goals[route.goals[-1]].position_m
            land_z = land_z_m(world, mission, last, agent.start_m)
        rl = route_legs(plan, mission, agent.id, land_z_m=land_z)
        if rl is not None:
            out[agent.id] = rl
    return out


def route_mission(rl: RouteLegs, mission: Mission) -> RouteMission:
    """The uploadable mission of one route and its stops."""
    legs = rl.legs
    goals = {g.id: g for g in mission.goals}
    by_index = sorted(rl.goal_waypoints.items(), key=lambda kv: kv[1])
    agent = next(a for a in mission.agents if a.id == legs.agent)
    returns = agent.return_to == "start" or not by_index  # no goals: the way home
    last_goal = by_index[-1][0] if by_index else HOME
    label = HOME if returns else last_goal
    vm = mission_from_legs(legs, label, mission.world.geo_origin)
    first_seq = vm.goal_seq - (len(legs.waypoints_m) - 1)
    stops = tuple(
        Stop(
            goal=g,
            seq=first_seq + k,
            p_world_m=goals[g].position_m,
            hold_s=legs.hold_at(k),
            last=first_seq + k == vm.land_seq and not legs.lands,
        )
        for g, k in by_index
    )
    end = Goal(label, vm.goal_m) if returns else goals[last_goal]
    return RouteMission(vm, end, stops)
