"""The agent-goal D*+ cost matrix: full (one search per row or column) or lazy exact.

Full: one multi-target search per agent, or per goal when goals are fewer (edge costs
are symmetric), never one search per pair. Pairs in different connected regions of the
passable grid are unreachable without any search (a connected-component labelling).

Lazy exact: start from admissible lower bounds (``2 x octile distance`` plus the larger of
half the excess cell value of the start and goal voxels and their escape-ball excess, see
:func:`gcs.planning.search.escape_excess`), solve the assignment on them, compute the
exact cost (A*) of every picked pair that is still a bound, and repeat until every picked
pair is exact. Then the assignment is optimal for the true costs, because every other
assignment costs at least its bound sum (for the bottleneck objective: its bound maximum).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from gcs.errors import PlanningError
from gcs.planning.lazy_search import astar_rows, escape_excess
from gcs.planning.plan_types import Assignment
from gcs.planning.search import SQRT2, SQRT3, Workspaces, multi_target_costs, voxel_ids

Solver = Callable[[NDArray[np.float64]], Assignment]


@dataclass
class CostMatrix:
    """Costs between start voxels (rows) and goal voxels (columns), voxel units."""

    costs: NDArray[np.float64]
    """inf where unreachable; the lower bound where ``exact`` is False."""
    exact: NDArray[np.bool_]
    """Which entries are exact D*+ costs."""
    paths: dict[tuple[int, int], NDArray[np.int64]] = field(default_factory=dict)
    """Voxel-id paths found on the way, by (row, column)."""
    searches: int = 0
    """Number of searches run."""
    expanded: int = 0
    """Voxels expanded over all searches."""
    rounds: int = 0
    """Assignment rounds of the lazy mode (0 for the full matrix)."""


def lower_bounds(
    cost: NDArray[np.float64],
    starts: NDArray[np.int64],
    goals: NDArray[np.int64],
    pool: Workspaces | None = None,
) -> NDArray[np.float64]:
    """Admissible bounds of the D*+ cost between every start and goal voxel, (A, G)."""
    s = np.asarray(starts, dtype=np.int64)[:, None, :]
    g = np.asarray(goals, dtype=np.int64)[None, :, :]
    d = np.sort(np.abs(s - g), axis=2)  # ascending: c <= b <= a
    c, b, a = d[..., 0], d[..., 1], d[..., 2]
    octile = SQRT3 * c + SQRT2 * (b - c) + (a - b)
    cs = cost[s[..., 0], s[..., 1], s[..., 2]]
    cg = cost[g[..., 0], g[..., 1], g[..., 2]]
    first_last = 0.5 * (cs - 1.0) + 0.5 * (cg - 1.0)
    sid = voxel_ids(cost.shape, starts)  # type: ignore[arg-type]
    gid = voxel_ids(cost.shape, goals)  # type: ignore[arg-type]
    bound = 2.0 * octile + np.maximum(first_last, escape_excess(cost, sid, gid, octile, pool))
    same = np.all(d == 0, axis=2)
    return np.asarray(np.where(same, 0.0, bound), dtype=np.float64)


def components(
    cost: NDArray[np.float64], starts: NDArray[np.int64], goals: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Label of the 26-connected passable region holding each start and each goal.

    Pairs in different regions are unreachable: no search has to flood a region to
    find that out.
    """
    from scipy.ndimage import label

    labels, _ = label(np.isfinite(cost), structure=np.ones((3, 3, 3), dtype=bool))
    s, g = np.asarray(starts).reshape(-1, 3), np.asarray(goals).reshape(-1, 3)
    return (
        labels[s[:, 0], s[:, 1], s[:, 2]].astype(np.int64),
        labels[g[:, 0], g[:, 1], g[:, 2]].astype(np.int64),
    )


def full_matrix(
    cost: NDArray[np.float64], starts: NDArray[np.int64], goals: NDArray[np.int64]
) -> CostMatrix:
    """Exact cost of every pair and its path: multi-target searches from the smaller side."""
    sid = voxel_ids(cost.shape, starts)  # type: ignore[arg-type]
    gid = voxel_ids(cost.shape, goals)  # type: ignore[arg-type]
    s_lab, g_lab = components(cost, starts, goals)
    m = np.full((len(sid), len(gid)), np.inf)
    paths: dict[tuple[int, int], NDArray[np.int64]] = {}
    expanded = searches = 0
    for region in np.intersect1d(s_lab, g_lab):
        rows, cols = np.flatnonzero(s_lab == region), np.flatnonzero(g_lab == region)
        found: dict[tuple[int, int], NDArray[np.int64]] = {}
        if len(rows) <= len(cols):
            sub, e = multi_target_costs(cost, sid[rows], gid[cols], paths=found)
            paths.update({(int(rows[r]), int(cols[c])): p for (r, c), p in found.items()})
        else:
            sub_t, e = multi_target_costs(cost, gid[cols], sid[rows], paths=found)
            sub = sub_t.T
            paths.update({(int(rows[r]), int(cols[c])): p[::-1] for (c, r), p in found.items()})
        m[np.ix_(rows, cols)] = sub
        expanded += e
        searches += min(len(rows), len(cols))
    return CostMatrix(m, np.ones(m.shape, dtype=bool), paths, searches, expanded)


def exact_pairs(
    cost: NDArray[np.float64],
    starts: NDArray[np.int64],
    goals: NDArray[np.int64],
    pairs: list[tuple[int, int]],
    matrix: CostMatrix,
    pool: Workspaces | None = None,
) -> None:
    """Exact costs of the given (row, column) pairs; writes costs, paths and counters.

    One A* per row towards all of its columns; every other goal that search settled on the
    way becomes exact too, and the others get the search's frontier bound where it is the
    larger (see :func:`gcs.planning.lazy_search.astar_rows`).
    """
    if not pairs:
        return
    by_row: dict[int, list[int]] = {}
    for i, j in pairs:
        by_row.setdefault(i, []).append(j)
    rows = np.array(sorted(by_row), dtype=np.int64)
    src = voxel_ids(cost.shape, starts[rows])  # type: ignore[arg-type]
    gid = voxel_ids(cost.shape, goals)  # type: ignore[arg-type]
    wanted = [gid[by_row[int(i)]] for i in rows]
    effort = np.array([matrix.costs[int(i), by_row[int(i)]].max() for i in rows])
    found, proved, paths, expanded = astar_rows(cost, src, wanted, gid, pool=pool, effort=effort)
    sub = matrix.costs[rows]
    matrix.costs[rows] = np.where(matrix.exact[rows], sub, np.maximum(sub, proved))
    new = np.isfinite(found) & ~matrix.exact[rows]
    for r, i in enumerate(rows):
        new[r, by_row[int(i)]] = True
    rr, cc = np.nonzero(new)
    costs = found[rr, cc]
    bound = matrix.costs[rows[rr], cc]
    below = costs < bound - 1e-9 * np.maximum(1.0, np.abs(costs))
    if np.any(below):
        q = int(np.flatnonzero(below)[0])
        raise PlanningError(
            f"exact cost {costs[q]:.6g} of pair {(int(rows[rr[q]]), int(cc[q]))} is below its "
            f"lower bound {bound[q]:.6g}: the cost model broke the bound's assumption"
        )
    matrix.costs[rows[rr], cc] = costs
    matrix.exact[rows[rr], cc] = True
    for r, i in enumerate(rows):
        for j in by_row[int(i)]:
            path = paths.get((r, int(gid[j])))
            if path is not None:
                matrix.paths[(int(i), j)] = path
    matrix.searches += len(rows)
    matrix.expanded += expanded


def lazy_matrix(
    cost: NDArray[np.float64],
    starts: NDArray[np.int64],
    goals: NDArray[np.int64],
    solve: Solver,
    max_rounds: int | None = None,
) -> tuple[CostMatrix, Assignment]:
    """Optimal assignment with exact costs for every picked pair, bounds elsewhere."""
    st = np.asarray(starts, dtype=np.int64)
    gl = np.asarray(goals, dtype=np.int64)
    pool = Workspaces(cost.size)  # kept between the rounds
    bounds = lower_bounds(cost, st, gl, pool)
    s_lab, g_lab = components(cost, st, gl)
    apart = s_lab[:, None] != g_lab[None, :]
    bounds[apart] = np.inf  # exact: different regions
    matrix = CostMatrix(bounds, apart.copy())
    rounds = bounds.size + 1 if max_rounds is None else max_rounds  # each round adds a pair
    for _ in range(rounds):
        matrix.rounds += 1
        assignment = solve(matrix.costs)
        todo = [p for p in assignment.pairs if not matrix.exact[p]]
        if not todo:
            return matrix, assignment
        exact_pairs(cost, st, gl, todo, matrix, pool)
    raise PlanningError("lazy cost matrix did not converge")  # unreachable: each round adds pairs
