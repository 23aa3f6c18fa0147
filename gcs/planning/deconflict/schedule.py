"""Deconfliction of a plan: predict every vehicle, find the conflicts, resolve them, and say
what was changed (the ``schedule``, ``predicted_min_separation_m`` and ``conflicts`` of
``gcs plan --json`` and plan.json)."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs.mission.spec import Mission, Vec3
from gcs.planning.deconflict.conflicts import (
    SAMPLE_DT_S,
    Conflict,
    Samples,
    find_conflicts,
    min_separation_m,
    sample,
)
from gcs.planning.deconflict.legs import path_legs
from gcs.planning.deconflict.predict import FlightLegs, Trajectory, predict
from gcs.planning.deconflict.profile import VehicleProfile
from gcs.planning.deconflict.refuse import ground_below_m
from gcs.planning.deconflict.replan import replan_path
from gcs.planning.deconflict.resolve import Change, resolve
from gcs.planning.plan_types import PathPlan
from gcs.planning.world import VoxelWorld

FloatArray = NDArray[np.float64]

PAD_RADIUS_M = 0.5
"""A goal this close (horizontally) to its vehicle's own start lands on its pad, m."""


@dataclass(frozen=True)
class AgentSchedule:
    """When one vehicle leaves and reaches its waypoints (s from the common start)."""

    start_delay_s: float
    waypoint_times_s: tuple[float, ...]
    """Predicted arrival at each mission waypoint (take-off point first, goal last)."""
    end_s: float
    """Predicted time it comes to rest at its goal (landed or hovering)."""
    replanned: bool = False


@dataclass(frozen=True)
class Deconfliction:
    """Schedules, predicted separation and the changes made for the conflicts."""

    paths: dict[str, PathPlan]
    """Every agent's path with its schedule (start delay; re-planned where needed)."""
    schedule: dict[str, AgentSchedule]
    predicted_min_separation_m: float
    conflicts_before: tuple[Conflict, ...]
    """Conflicts of the plan as the D*+ paths alone would fly it."""
    changes: tuple[Change, ...]
    unresolved: tuple[Conflict, ...]
    """Conflicts left after resolution (empty when every pair is kept apart)."""
    separation_m: float
    makespan_s: float
    makespan_unconstrained_s: float
    elapsed_s: float
    enabled: bool = True
    """False: predicted only (``gcs fly --no-deconflict``), nothing changed."""
    trajectories: dict[str, Trajectory] = field(default_factory=dict, compare=False)
    cpu_s: float = 0.0
    """Processor time the deconfliction took, s (``elapsed_s`` is wall time: it grows when
    other processes share the processor)."""

    def conflicts_json(self) -> list[dict[str, Any]]:
        """The ``conflicts`` key: each conflict of the unscheduled plan and what resolved it."""
        by_agent = {c.agent: c for c in self.changes}
        out = []
        for c in self.conflicts_before:
            change = by_agent.get(c.b) or by_agent.get(c.a)
            out.append(
                {
                    "agents": [c.a, c.b],
                    "time_s": round(c.time_s, 2),
                    "distance_m": round(c.distance_m, 3),
                    "point_m": [round(v, 2) for v in c.point_m],
                    "resolved_by": change.describe() if change is not None else None,
                }
            )
        return out

    def to_json(self) -> dict[str, Any]:
        """The deconfliction keys of the plan object."""
        return {
            "schedule": {
                a: {
                    "start_delay_s": round(s.start_delay_s, 2),
                    "waypoint_times_s": [round(t, 2) for t in s.waypoint_times_s],
                    "end_s": round(s.end_s, 2),
                    "replanned": s.replanned,
                }
                for a, s in self.schedule.items()
            },
            "predicted_min_separation_m": _finite(self.predicted_min_separation_m),
            "separation_m": self.separation_m,
            "deconflicted": self.enabled,
            "conflicts": self.conflicts_json(),
            "unresolved_conflicts": [
                {"agents": [c.a, c.b], "time_s": round(c.time_s, 2), "distance_m": c.distance_m}
                for c in self.unresolved
            ],
            "makespan_s": round(self.makespan_s, 2),
            "makespan_unconstrained_s": round(self.makespan_unconstrained_s, 2),
            "deconfliction_s": self.elapsed_s,
        }


def _finite(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None


def land_z_m(world: VoxelWorld, mission: Mission, goal_m: Vec3, start_m: Vec3) -> float:
    """Where a landing at the goal stops: the ground under it, or the vehicle's own pad."""
    ground = ground_below_m(world, mission.world.bounds_min_m[2], goal_m[0], goal_m[1], goal_m[2])
    pad = np.hypot(goal_m[0] - start_m[0], goal_m[1] - start_m[1]) <= PAD_RADIUS_M
    return max(ground, start_m[2]) if pad and start_m[2] <= goal_m[2] else ground


def deconflict_paths(
    mission: Mission,
    world: VoxelWorld,
    cost: NDArray[np.float64],
    paths: Mapping[str, PathPlan],
    starts_m: Mapping[str, Vec3],
    *,
    airborne: frozenset[str] = frozenset(),
    parked_m: Mapping[str, Vec3] | None = None,
    fixed: Mapping[str, FlightLegs] | None = None,
    enabled: bool = True,
) -> Deconfliction:
    """Predict, check and (when enabled) resolve the plan's conflicts.

    ``starts_m``: where each vehicle is when its mission starts (its pad, or where it flies
    now for ``airborne`` ones); ``parked_m``: vehicles that stay where they are (unassigned
    ones on their pads, vehicles holding in the air); ``fixed``: vehicles that fly on with
    missions this does not change (obstacles in time)."""
    t0, cpu0 = time.perf_counter(), time.process_time()
    flight = mission.flight
    profile = VehicleProfile.from_flight(flight)
    goals = {g.id: g.position_m for g in mission.goals}
    legs: dict[str, FlightLegs] = {}
    for a, p in paths.items():
        start = starts_m[a]
        legs[a] = path_legs(
            dataclasses.replace(p, start_delay_s=0.0),
            start,
            goals[p.goal],
            flight,
            land_z_m=land_z_m(world, mission, goals[p.goal], start),
            airborne=a in airborne,
        )
    parked = dict(parked_m or {})
    sep = flight.separation_m
    margin = profile.timing_margin_s
    before_traj = {a: predict(lg, profile) for a, lg in legs.items()}
    horizon = max((t.end_s for t in before_traj.values()), default=0.0) + 1.0
    fixed_traj = {a: predict(lg, profile) for a, lg in (fixed or {}).items()}
    horizon = max([horizon, *(t.end_s + 1.0 for t in fixed_traj.values())])
    rest_m = profile.rest_margin_m
    before_samples = trajectory_samples(before_traj, parked, horizon, fixed_traj)
    before = find_conflicts(before_samples, sep, margin, rest_m)
    new_paths = dict(paths)
    changes: tuple[Change, ...] = ()
    if not enabled or not before:
        final_legs, trajs = legs, before_traj
    else:
        made: dict[tuple[str, tuple[Vec3, ...]], PathPlan] = {}
        """Re-planned paths by (agent, waypoints of their legs): the one the result flies."""

        def replan(agent: str, avoid: FloatArray, distance_m: float) -> FlightLegs | None:
            p = replan_path(world, cost, paths[agent], avoid, distance_m)
            if p is None:
                return None
            lg = legs[agent]
            new = path_legs(
                p, lg.start_m, goals[p.goal], flight, land_z_m=lg.land_z_m,
                airborne=agent in airborne,
            )  # fmt: skip
            made[(agent, new.waypoints_m)] = p
            return new

        res = resolve(legs, profile, sep, parked_m=parked, fixed=fixed, replan=replan)
        final_legs, trajs, changes = res.legs, res.trajectories, res.changes
        for c in changes:
            if c.replanned:
                new_paths[c.agent] = made[(c.agent, final_legs[c.agent].waypoints_m)]
    horizon = max([*(t.end_s for t in trajs.values()), *(t.end_s for t in fixed_traj.values())])
    after_samples = trajectory_samples(trajs, parked, horizon + 1.0, fixed_traj)
    unresolved = find_conflicts(after_samples, sep, margin, rest_m) if enabled else before
    replanned_agents = {c.agent for c in changes if c.replanned}
    for a, lg in final_legs.items():
        new_paths[a] = dataclasses.replace(new_paths[a], start_delay_s=lg.start_delay_s)
    schedule = {
        a: AgentSchedule(
            final_legs[a].start_delay_s,
            trajs[a].waypoint_times_s,
            trajs[a].end_s,
            a in replanned_agents,
        )
        for a in paths
    }
    return Deconfliction(
        paths=new_paths,
        schedule=schedule,
        predicted_min_separation_m=min_separation_m(after_samples),
        conflicts_before=tuple(before),
        changes=tuple(changes),
        unresolved=tuple(unresolved),
        separation_m=sep,
        makespan_s=max((t.end_s for t in trajs.values()), default=0.0),
        makespan_unconstrained_s=max((t.end_s for t in before_traj.values()), default=0.0),
        elapsed_s=time.perf_counter() - t0,
        enabled=enabled,
        trajectories=dict(trajs),
        cpu_s=time.process_time() - cpu0,
    )


def trajectory_samples(
    trajs: Mapping[str, Trajectory],
    parked: Mapping[str, Vec3],
    horizon_s: float,
    fixed: Mapping[str, Trajectory] | None = None,
) -> Samples:
    """Flying, fixed and parked vehicles on one time grid up to ``horizon_s``, with when each
    moves and when it rests at its final point (what :func:`find_conflicts` reads)."""
    still = [
        Trajectory(a, np.array([0.0, 1.0]), np.array([p, p], dtype=np.float64), (), 0.0)
        for a, p in parked.items()
    ]
    flying = [*trajs.values(), *(fixed or {}).values()]
    s = sample([*flying, *still], horizon_s, SAMPLE_DT_S)
    t = s.dt_s * np.arange(s.points_m.shape[1])
    moving = np.zeros(s.points_m.shape[:2], dtype=bool)
    resting = np.zeros(s.points_m.shape[:2], dtype=bool)
    for k, tr in enumerate(flying):  # parked ones never move
        moving[k] = (t >= tr.start_s) & (t <= tr.end_s)
        resting[k] = t > tr.end_s
    return dataclasses.replace(s, moving=moving, resting=resting)
