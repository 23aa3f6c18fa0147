"""Plan a mission: voxel world, D*+ costs, cost matrix, assignment, flyable paths, and their
deconfliction in time (:mod:`gcs.planning.deconflict`)."""

from __future__ import annotations

import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import numpy as np
from numpy.typing import NDArray

from gcs.errors import MissionError, PlanningError
from gcs.mission.spec import Mission, Vec3
from gcs.planning.assign import solve_assignment
from gcs.planning.costmatrix import CostMatrix, lazy_matrix
from gcs.planning.costmatrix import full_matrix as compute_full_matrix
from gcs.planning.deconflict.refuse import check_endpoints
from gcs.planning.deconflict.schedule import deconflict_paths
from gcs.planning.plan_types import Assignment, PathPlan, PlanResult
from gcs.planning.search import astar_pairs, voxel_ids, voxel_indices
from gcs.planning.simplify import path_clearance_m, path_length_m, waypoints_m
from gcs.planning.world import OCCUPIED, VoxelWorld


@contextmanager
def _timed(timings: dict[str, float], stage: str) -> Iterator[None]:
    t0 = time.perf_counter()
    try:
        yield
    finally:
        timings[stage] = timings.get(stage, 0.0) + time.perf_counter() - t0


def _select(names: Sequence[str], wanted: list[str] | None, what: str) -> list[int]:
    if wanted is None:
        return list(range(len(names)))
    index = {n: i for i, n in enumerate(names)}
    missing = [w for w in wanted if w not in index]
    if missing:
        raise PlanningError(f"unknown {what} id(s): {', '.join(missing)}")
    if len(set(wanted)) != len(wanted):
        raise PlanningError(f"{what} ids given twice: {wanted}")
    return [index[w] for w in wanted]


def _check_voxel(
    world: VoxelWorld, mission: Mission, p: Vec3, fld: str, owner: str
) -> NDArray[np.int64]:
    """Voxel of a start or goal; MissionError naming the field when outside or in an obstacle."""
    idx = world.voxel_of(p)
    if not world.index_in_bounds(idx):
        raise MissionError(
            str(mission.path),
            fld,
            f"{owner} at {list(p)} is outside the world bounds (voxel {list(idx)})",
        )
    if world.state_of(idx) == OCCUPIED:
        where = f"the map {mission.world.map_path}" if mission.world.map_path else "an obstacle"
        raise MissionError(
            str(mission.path), fld, f"{owner} is inside {where} at voxel {list(idx)}"
        )
    return np.asarray(idx, dtype=np.int64)


def _endpoints(
    world: VoxelWorld,
    mission: Mission,
    agents: list[int],
    goals: list[int],
    starts_m: dict[str, Vec3] | None,
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    starts = []
    for i in agents:
        a = mission.agents[i]
        if starts_m is not None and a.id in starts_m:
            p, fld = starts_m[a.id], f"starts_m[{a.id!r}]"
        else:
            p, fld = a.start_m, f"agents[{i}].start_m"
        try:
            starts.append(_check_voxel(world, mission, p, fld, a.id))
        except MissionError as exc:
            if starts_m is not None and a.id in starts_m:
                raise PlanningError(f"current position of {a.id}: {exc.problem}") from None
            raise
    ends = [
        _check_voxel(
            world,
            mission,
            mission.goals[j].position_m,
            f"goals[{j}].position_m",
            mission.goals[j].id,
        )
        for j in goals
    ]
    return np.array(starts, dtype=np.int64).reshape(-1, 3), np.array(ends, dtype=np.int64).reshape(
        -1, 3
    )


def _paths(
    world: VoxelWorld,
    cost: NDArray[np.float64],
    matrix: CostMatrix,
    assignment: Assignment,
    starts: NDArray[np.int64],
    goals: NDArray[np.int64],
    agent_ids: list[str],
    goal_ids: list[str],
) -> dict[str, PathPlan]:
    todo = [p for p in assignment.pairs if p not in matrix.paths]
    if todo:
        src = voxel_ids(world.shape, np.array([starts[i] for i, _ in todo]))
        dst = voxel_ids(world.shape, np.array([goals[j] for _, j in todo]))
        _, found, _ = astar_pairs(cost, src, dst)
        matrix.paths.update(zip(todo, found, strict=True))
    clearance = world.clearance_m()
    plans: dict[str, PathPlan] = {}
    for i, j in assignment.pairs:
        vox = voxel_indices(world.shape, matrix.paths[(i, j)])
        plans[agent_ids[i]] = PathPlan(
            agent=agent_ids[i],
            goal=goal_ids[j],
            cost=float(matrix.costs[i, j]),
            voxels=tuple((int(a), int(b), int(c)) for a, b, c in vox),
            waypoints_m=tuple(
                waypoints_m(vox, cost, clearance, world.origin_m, world.resolution_m)
            ),
            length_m=path_length_m(vox, world.resolution_m),
            min_clearance_m=path_clearance_m(vox, clearance),
        )
    return plans


def pin_mask(
    mission: Mission, agent_ids: list[str], goal_ids: list[str]
) -> NDArray[np.bool_] | None:
    """(agents, goals): the pairs the goals' ``assigned_to`` allow (None: no goal pinned).
    A pinned goal may go to its agent only (to nobody when that agent is not planned for,
    e.g. lost in flight), and that agent to its pinned goal only while the goal is planned."""
    pinned = {g.id: g.assigned_to for g in mission.goals if g.assigned_to is not None}
    if not pinned:
        return None
    allowed = np.ones((len(agent_ids), len(goal_ids)), dtype=bool)
    for j, gid in enumerate(goal_ids):
        owner = pinned.get(gid)
        if owner is None:
            continue
        allowed[:, j] = False
        if owner in agent_ids:
            i = agent_ids.index(owner)
            allowed[i, :] = False
            allowed[i, j] = True
    return allowed


def plan_mission(
    mission: Mission,
    *,
    full_matrix: bool = True,
    starts_m: dict[str, Vec3] | None = None,
    agent_ids: list[str] | None = None,
    goal_ids: list[str] | None = None,
    world: VoxelWorld | None = None,
    allow_partial: bool = False,
    deconflict: bool = True,
) -> PlanResult:
    """Cost matrix, optimal assignment and paths for a mission (or a subset, from given starts).

    ``full_matrix=False`` evaluates lazily: exact costs only for pairs the assignment can
    pick, lower bounds elsewhere (see :mod:`gcs.planning.costmatrix`). ``starts_m`` overrides
    agents'
    start positions (re-planning in flight); ``agent_ids`` / ``goal_ids`` select a subset.
    Raises MissionError (a start or goal in an occupied voxel of the map; starts or goals
    closer than ``separation_m``; a goal whose landing is blocked, see
    :mod:`gcs.planning.deconflict.refuse`), PlanningError and AssignmentError (no complete
    assignment, unless ``allow_partial``).

    From the mission's starts (no ``starts_m``) the paths are deconflicted: predicted in
    time, and given start delays or re-planned until every pair keeps ``separation_m``
    (``deconflict=False``: predicted and checked only). A re-plan in flight (``starts_m``)
    is deconflicted by its caller, who knows which vehicles fly (:mod:`gcs.core.reassign`).
    """
    timings: dict[str, float] = {}
    ai = _select([a.id for a in mission.agents], agent_ids, "agent")
    gi = _select([g.id for g in mission.goals], goal_ids, "goal")
    if not ai or not gi:
        raise PlanningError("at least one agent and one goal are needed")
    a_names = [mission.agents[i].id for i in ai]
    g_names = [mission.goals[j].id for j in gi]
    with _timed(timings, "world"):
        world = world if world is not None else VoxelWorld.from_spec(mission.world)
    check_endpoints(mission, world, starts=starts_m is None, goal_ids=g_names)
    with _timed(timings, "costs"):
        cost = world.cell_costs(mission.planner)
        starts, goals = _endpoints(world, mission, ai, gi, starts_m)

    pins = pin_mask(mission, a_names, g_names)

    def solve(m: NDArray[np.float64]) -> Assignment:
        with _timed(timings, "assignment"):
            return solve_assignment(
                m if pins is None else np.where(pins, m, np.inf),
                mission.planner.objective,
                allow_partial=allow_partial,
                goal_names=g_names,
                capt_ties=True,
            )

    if full_matrix:
        with _timed(timings, "matrix"):
            matrix = compute_full_matrix(cost, starts, goals)
        assignment = solve(matrix.costs)
    else:
        t0 = time.perf_counter()
        matrix, assignment = lazy_matrix(cost, starts, goals, solve)
        timings["matrix"] = time.perf_counter() - t0 - timings.get("assignment", 0.0)
    with _timed(timings, "paths"):
        paths = _paths(world, cost, matrix, assignment, starts, goals, a_names, g_names)
    dec = None
    if starts_m is None:
        with _timed(timings, "deconflict"):
            pads = {a.id: a.start_m for a in mission.agents}
            parked = {a: p for a, p in pads.items() if a not in paths}
            dec = deconflict_paths(
                mission, world, cost, paths, pads, parked_m=parked, enabled=deconflict
            )
            paths = dec.paths
    timings["total"] = sum(timings.values())
    return PlanResult(
        tuple(a_names), tuple(g_names), matrix.costs, matrix.exact, assignment, paths, timings,
        dec,
    )  # fmt: skip
