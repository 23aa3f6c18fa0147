"""Refusals before anything flies: starts or goals closer than the separation (with landings:
also the points where they land, e.g. two goals above one another), and goals whose descent
to the ground is blocked or lands the body on an edge (where the simulator's crash check,
the body sphere touching an occupied voxel, would fire on touch-down).

The ground under a point is the top of the highest occupied voxel of its column at or below
it, or the world floor (``bounds_min_m`` z): the simulator's ground model without the launch
pads (a pad is ground only for its own vehicle).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np

from gcs.errors import MissionError
from gcs.mission.spec import Mission, Vec3
from gcs.planning.world import OCCUPIED, VoxelWorld

FOOTPRINT_POINTS = 16
"""Points on the body's rim where the ground is probed (and its centre)."""
FLAT_TOL_M = 1e-6
"""Ground heights under the footprint this close count as one level, m."""


def ground_below_m(
    world: VoxelWorld, floor_z_m: float, x_m: float, y_m: float, z_m: float
) -> float:
    """Ground z under (x, y) at or below z_m (see the module docstring)."""
    i, j, _ = world.voxel_of((x_m, y_m, z_m))
    nx, ny, nz = world.shape
    if not (0 <= i < nx and 0 <= j < ny):
        return floor_z_m
    res, oz = world.resolution_m, world.origin_m[2]
    column = world.occupancy[i, j] == OCCUPIED
    tops = oz + (np.arange(nz) + 1) * res
    below = np.flatnonzero(column & (tops <= z_m + 1e-9))
    return max(floor_z_m, float(tops[below[-1]])) if below.size else floor_z_m


def footprint_grounds_m(
    world: VoxelWorld, floor_z_m: float, p_m: Vec3, radius_m: float
) -> list[float]:
    """Ground z under the centre and rim of a body of radius_m at p_m."""
    angles = np.linspace(0.0, 2.0 * math.pi, FOOTPRINT_POINTS, endpoint=False)
    pts = [(p_m[0], p_m[1])] + [
        (p_m[0] + radius_m * math.cos(a), p_m[1] + radius_m * math.sin(a)) for a in angles
    ]
    return [ground_below_m(world, floor_z_m, x, y, p_m[2]) for x, y in pts]


def lands_flat(mission: Mission, world: VoxelWorld, p_m: Vec3) -> bool:
    """A body of the mission's radius descending straight down from p_m meets flat ground
    (no edge or overhang under its rim): where a hovering vehicle may be landed."""
    floor = mission.world.bounds_min_m[2]
    grounds = footprint_grounds_m(world, floor, p_m, mission.flight.body_radius_m)
    return max(grounds) - min(grounds) <= FLAT_TOL_M


def _too_close(
    mission: Mission, names: Sequence[str], points: Sequence[Vec3], fields: Sequence[str], what: str
) -> None:
    sep = mission.flight.separation_m
    for (a, pa), (b, pb) in itertools.combinations(zip(names, points, strict=True), 2):
        d = math.dist(pa, pb)
        if d < sep:
            fld = fields[names.index(b)]
            raise MissionError(
                str(mission.path),
                fld,
                f"{what} {a} and {b} are {d:.2f} m apart, closer than [flight] separation_m = "
                f"{sep:g} m",
            )


def check_endpoints(
    mission: Mission,
    world: VoxelWorld,
    *,
    starts: bool = True,
    goal_ids: Sequence[str] | None = None,
) -> None:
    """MissionError naming the first start pair, goal pair or goal refused (see module)."""
    if starts:
        agents = mission.agents
        _too_close(
            mission,
            [a.id for a in agents],
            [a.start_m for a in agents],
            [f"agents[{i}].start_m" for i in range(len(agents))],
            "starts of",
        )
    goals = [g for g in mission.goals if goal_ids is None or g.id in goal_ids]
    fields = [f"goals[{mission.goals.index(g)}].position_m" for g in goals]
    _too_close(mission, [g.id for g in goals], [g.position_m for g in goals], fields, "goals")
    if mission.flight.at_goal != "land":
        return
    floor = mission.world.bounds_min_m[2]
    body = mission.flight.body_radius_m
    landings = [
        (g.position_m[0], g.position_m[1], ground_below_m(world, floor, *g.position_m))
        for g in goals
    ]
    _too_close(mission, [g.id for g in goals], landings, fields, "landing points of goals")
    for g, fld in zip(goals, fields, strict=True):
        grounds = footprint_grounds_m(world, floor, g.position_m, body)
        if max(grounds) - min(grounds) > FLAT_TOL_M:
            raise MissionError(
                str(mission.path),
                fld,
                f"goal {g.id}: the descent to the ground is blocked or lands the {body:g} m body "
                f"on an edge (ground under it from {min(grounds):.2f} to {max(grounds):.2f} m); "
                'move the goal, or set [flight] at_goal = "hover"',
            )
