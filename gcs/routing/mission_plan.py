"""Plan a routes mission (``[planner] assignment = "routes"``): D*+ costs between all points,
flight times per vehicle (its own speed), the routes, and the flyable path of every leg.

The solver sees the D*+ costs (risk included, the same costs the one-to-one planner assigns
on) as lengths: each cost over :data:`gcs.planning.costmodel.FREE_COST_PER_M`, which bounds the
length of its path from above (a risky leg counts as longer), over each vehicle's cruise speed,
plus the accelerations, take-off and landing (:mod:`gcs.routing.leg_time`). The legs of the
chosen routes are then searched again (A*, one per leg) for their voxel paths and simplified
waypoints, as ``gcs plan`` gives them for one-to-one missions, and the routes are timed again
on those waypoints as the vehicles fly them.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs.errors import MissionError
from gcs.mission.spec import Mission, Vec3
from gcs.planning.costmodel import FREE_COST_PER_M, cell_costs
from gcs.planning.search import astar_pairs, voxel_ids, voxel_indices
from gcs.planning.simplify import path_length_m, waypoints_m
from gcs.planning.world import OCCUPIED, VoxelWorld
from gcs.routing.costs import DEFAULT_NEAREST, point_costs
from gcs.routing.leg_time import flown_leg_s, leg_overheads
from gcs.routing.problem import RouteGoal, RouteVehicle, RoutingProblem, RoutingSolution
from gcs.routing.schedule import route_times
from gcs.routing.solve import solve


@dataclass(frozen=True)
class RouteLeg:
    """One flown leg of a route: to a goal, or back to the start (``to`` is the agent)."""

    to: str
    cost_m: float
    """D*+ cost, metres."""
    length_m: float
    waypoints_m: tuple[Vec3, ...]


@dataclass(frozen=True)
class RoutePlan:
    """A routes mission planned: the problem, its solution, the legs, the time per stage."""

    agents: tuple[str, ...]
    goals: tuple[str, ...]
    problem: RoutingProblem = field(repr=False)
    solution: RoutingSolution
    legs: dict[str, tuple[RouteLeg, ...]]
    timings_s: dict[str, float]
    ends_m: dict[str, Vec3] = field(default_factory=dict)
    """Agent id -> where its route returns to when that is not its start (its pad, for a
    vehicle re-routed in the air)."""
    airborne: frozenset[str] = frozenset()
    """Agents whose routes start in the air (no take-off): re-routed in flight."""

    def to_json(self) -> dict[str, Any]:
        """The ``gcs plan --json`` object of a routes mission (inf as null)."""

        def num(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        sol = self.solution
        routes = {}
        for r in sol.routes:
            aid = self.agents[r.vehicle]
            routes[aid] = {
                "goals": [self.goals[g] for g in r.goals],
                "depart_s": r.depart_s,
                "end_s": r.end_s,
                "flight_s": r.flight_s,
                "duration_s": r.duration_s,
                "stops": [
                    {
                        "goal": self.goals[s.goal],
                        "arrive_s": s.arrive_s,
                        "start_s": s.start_s,
                        "served_s": s.served_s,
                    }
                    for s in r.stops
                ],
                "legs": [
                    {
                        "to": leg.to,
                        "cost_m": leg.cost_m,
                        "length_m": leg.length_m,
                        "waypoints_m": [list(w) for w in leg.waypoints_m],
                    }
                    for leg in self.legs[aid]
                ],
            }
        return {
            "assignment": "routes",
            "objective": sol.objective,
            "agents": list(self.agents),
            "goals": list(self.goals),
            "routes": routes,
            "unserved": {self.goals[u.goal]: u.reason for u in sol.unserved},
            "cost_s": num(sol.cost),
            "sum_flight_s": num(sol.sum_flight_s),
            "makespan_s": num(sol.makespan_s),
            "timings_s": dict(self.timings_s),
        }


def routing_problem(
    mission: Mission, cost_m: NDArray[np.float64], airborne: Collection[str] = ()
) -> RoutingProblem:
    """The mission's fleet and goals as a routing problem on the all-points D*+ costs (as
    the lengths they bound); each vehicle's endurance less the mission's battery reserve;
    ``airborne``: the agents that start in the air."""
    vehicles = []
    for a in mission.agents:
        speed_mps = a.cruise_speed_mps or mission.flight.cruise_speed_mps
        over = leg_overheads(mission.flight, speed_mps)
        vehicles.append(
            RouteVehicle(
                name=a.id,
                speed_mps=speed_mps,
                leg_overhead_s=over.leg_s,
                takeoff_s=over.takeoff_s,
                landing_s=over.landing_s,
                capabilities=frozenset(a.capabilities),
                payload_kg=a.payload_kg,
                endurance_s=a.endurance_s * (1.0 - mission.flight.battery_reserve),
                return_to=a.return_to,
                airborne=a.id in airborne,
            )
        )
    goals = tuple(
        RouteGoal(
            name=g.id,
            service_s=g.service_s,
            requires=frozenset(g.requires),
            payload_kg=g.payload_kg,
            earliest_s=g.earliest_s,
            latest_s=g.latest_s,
        )
        for g in mission.goals
    )
    length_m = cost_m / FREE_COST_PER_M
    return RoutingProblem(tuple(vehicles), goals, length_m, mission.planner.route_objective)


def _voxel(world: VoxelWorld, mission: Mission, p: Vec3, fld: str) -> tuple[int, int, int]:
    idx = world.voxel_of(p)
    if not world.index_in_bounds(idx):
        raise MissionError(str(mission.path), fld, f"{list(p)} is outside the world bounds")
    if world.state_of(idx) == OCCUPIED:
        raise MissionError(str(mission.path), fld, f"is inside the map at voxel {list(idx)}")
    return idx


def plan_routes(
    mission: Mission,
    world: VoxelWorld | None = None,
    progress: Callable[[float], None] | None = None,
    *,
    ends_m: Mapping[str, Vec3] | None = None,
    airborne: Collection[str] = (),
) -> RoutePlan:
    """Costs, routes and leg paths of a routes mission (its [planner] time_limit_s).

    ``ends_m``: agent id -> where its route returns to, when not its start (a vehicle
    re-routed in the air returns to its pad); ``airborne``: the agents that start in the air.
    An airborne agent that returns (``return = "start"``) but is left without goals still
    gets its leg back to its end.
    """
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    world = world if world is not None else VoxelWorld.from_spec(mission.world)
    cost = cell_costs(world.occupancy, mission.planner)
    starts = np.array(
        [
            _voxel(world, mission, a.start_m, f"agents[{i}].start_m")
            for i, a in enumerate(mission.agents)
        ]
    )
    goals = np.array(
        [
            _voxel(world, mission, g.position_m, f"goals[{j}].position_m")
            for j, g in enumerate(mission.goals)
        ]
    )
    ends = starts.copy()
    for i, a in enumerate(mission.agents):
        if ends_m is not None and a.id in ends_m:
            ends[i] = _voxel(world, mission, ends_m[a.id], f"agents[{i}] end")
    timings["world"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    nearest = DEFAULT_NEAREST if len(goals) > 2 * DEFAULT_NEAREST else None
    apart = [i for i in range(len(starts)) if not np.array_equal(ends[i], starts[i])]
    pc = point_costs(
        cost, np.concatenate([starts, ends[apart]]), goals, world.resolution_m, nearest
    )
    timings["costs"] = time.perf_counter() - t0
    problem = routing_problem(mission, _with_ends(pc.cost_m, len(starts), apart), airborne)
    solution = solve(problem, mission.planner.time_limit_s, progress)
    timings["routes"] = solution.solve_s
    t0 = time.perf_counter()
    homing = {  # airborne, and home is where its route ends
        i for i, a in enumerate(mission.agents) if a.id in airborne and a.return_to == "start"
    }
    legs = _legs(world, cost, problem, solution, np.concatenate([starts, goals]), ends, homing)
    ends_at = {a.id: (ends_m or {}).get(a.id, a.start_m) for a in mission.agents}
    problem, solution = _exact_legs(mission, problem, solution, legs, ends_at)
    timings["paths"] = time.perf_counter() - t0
    timings["total"] = sum(timings.values())
    return RoutePlan(
        agents=tuple(a.id for a in mission.agents),
        goals=tuple(g.id for g in mission.goals),
        problem=problem,
        solution=solution,
        legs=legs,
        timings_s=timings,
        ends_m={a.id: ends_m[a.id] for a in mission.agents if ends_m and a.id in ends_m},
        airborne=frozenset(airborne),
    )


def _with_ends(cost_m: NDArray[np.float64], n_v: int, apart: list[int]) -> NDArray[np.float64]:
    """The (P, P) costs of starts and goals from costs whose points are the starts, the ends
    of the vehicles ``apart`` (ends not at their starts), then the goals: a vehicle's row is
    from its start, its column is to its end (the matrix is no longer symmetric)."""
    n_e = len(apart)
    idx = np.concatenate([np.arange(n_v), np.arange(n_v + n_e, len(cost_m))])
    out: NDArray[np.float64] = cost_m[np.ix_(idx, idx)].copy()
    for e, v in enumerate(apart):
        out[:, v] = cost_m[idx, n_v + e]
        out[v, v] = 0.0
    return out


def _exact_legs(
    mission: Mission,
    problem: RoutingProblem,
    solution: RoutingSolution,
    legs: Mapping[str, tuple[RouteLeg, ...]],
    ends_m: Mapping[str, Vec3],
) -> tuple[RoutingProblem, RoutingSolution]:
    """The routes timed again on their flown legs: each flown leg's entry becomes the
    length that gives, at its vehicle's speed and with its overheads, the time its simplified
    waypoints take (one go-to per waypoint, :func:`gcs.routing.leg_time.flown_leg_s`).

    A leg's waypoints are never longer than the length its D*+ cost bounds, but a leg of
    several waypoints stops at each of them: a route may end later than the solver saw. What
    the flight then predicts (windows missed, battery) is checked on the predicted
    trajectories (:mod:`gcs.routing.route_deconflict`).
    """
    if problem.cost_m.ndim != 2:
        return problem, solution
    cost_m = problem.cost_m.copy()
    n_v, up = problem.n_vehicles, mission.flight.takeoff_alt_m
    for r in solution.routes:
        veh, agent = problem.vehicles[r.vehicle], mission.agents[r.vehicle]
        start, end = agent.start_m, ends_m[agent.id]
        here = start if veh.airborne else (start[0], start[1], start[2] + up)
        chain = [r.vehicle] + [n_v + g for g in r.goals] + [r.vehicle]
        for leg, a, b in zip(legs[agent.id], chain, chain[1:], strict=False):
            if a == b:  # an airborne vehicle's way home without goals: no routing edge
                continue
            there = (end[0], end[1], end[2] + up) if b < n_v else mission.goals[b - n_v].position_m
            t_s = flown_leg_s([here, *leg.waypoints_m[1:-1], there], veh.speed_mps, mission.flight)
            cost_m[a, b] = max(0.0, t_s - veh.leg_overhead_s) * veh.speed_mps
            here = there
    exact = replace(problem, cost_m=cost_m)
    routes = tuple(route_times(exact, r.vehicle, list(r.goals)) for r in solution.routes)
    return exact, replace(solution, routes=routes)


def _legs(
    world: VoxelWorld,
    cost: NDArray[np.float64],
    problem: RoutingProblem,
    solution: RoutingSolution,
    points: NDArray[np.int64],
    ends: NDArray[np.int64],
    homing: set[int],
) -> dict[str, tuple[RouteLeg, ...]]:
    """The voxel path and waypoints of every leg of every route (one A* per leg), in route
    order. A leg back to vehicle ``v`` ends at ``ends[v]``; a vehicle in ``homing`` without
    goals flies its leg to its end."""
    n_v = problem.n_vehicles
    pairs: list[tuple[int, int, int]] = []  # (vehicle, from point, to point)
    for r in solution.routes:
        chain = [r.vehicle] + [n_v + g for g in r.goals]
        back = problem.vehicles[r.vehicle].return_to == "start"
        if (r.stops and back) or (not r.stops and r.vehicle in homing):
            chain.append(r.vehicle)
        pairs += [(r.vehicle, a, b) for a, b in itertools.pairwise(chain)]
    found: list[NDArray[np.int64]] = []
    searched = np.zeros(0)
    if pairs:
        src = voxel_ids(world.shape, points[[a for _, a, _ in pairs]])
        dst = voxel_ids(
            world.shape, np.array([ends[b] if b < n_v else points[b] for _, _, b in pairs])
        )
        searched, found, _ = astar_pairs(cost, src, dst)
    clearance = world.clearance_m()
    legs: dict[str, list[RouteLeg]] = {v.name: [] for v in problem.vehicles}
    for (v, _, b), ids, c in zip(pairs, found, searched, strict=True):
        vox = voxel_indices(world.shape, ids)
        to = problem.vehicles[b].name if b < n_v else problem.goals[b - n_v].name
        legs[problem.vehicles[v].name].append(
            RouteLeg(
                to=to,
                cost_m=float(c) * world.resolution_m,
                length_m=path_length_m(vox, world.resolution_m),
                waypoints_m=tuple(
                    waypoints_m(vox, cost, clearance, world.origin_m, world.resolution_m)
                ),
            )
        )
    return {k: tuple(v) for k, v in legs.items()}
