"""D*+ costs between all points of a routing problem: agents' starts and goals.

Exact mode: one multi-target search per goal (:func:`gcs.planning.search.multi_target_costs`,
the searches of the full cost matrix) towards every start and goal, never one search per pair.
D*+ edge costs are symmetric, so a goal's search also gives the costs from every start to it and
back: no search from a start is needed.

Nearest mode (``nearest=K``, for many goals): one search per point towards only its nearest
goals by octile distance (K for a goal, 2K for a start), which stops as soon as those are
settled, so it floods a small ball instead of the whole map. Every other cost is an upper
bound: the cheapest chain of exact costs through other points (a shortest path over the
exact entries). A good route flies short legs, which are exact; a leg the
solver picks among the bounds is never shorter than planned, only longer in the plan than in
the air, so no time window or endurance the plan keeps is broken when it is flown.

Points in different connected regions of the passable grid are unreachable without a search
(:func:`gcs.planning.costmatrix.components`). Start-to-start costs are never used and stay inf.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

from gcs.planning.costmatrix import components
from gcs.planning.search import SQRT2, SQRT3, multi_target_costs, voxel_ids

DEFAULT_NEAREST = 24
"""Goals each goal's search settles in nearest mode."""


@dataclass(frozen=True)
class PointCosts:
    """Costs between all points (starts first, then goals), metres of D*+ cost."""

    cost_m: NDArray[np.float64]
    """(P, P); inf where unreachable (and between two starts)."""
    exact: NDArray[np.bool_]
    """Which entries are exact D*+ costs (the rest are upper bounds)."""
    searches: int
    """Searches run."""
    expanded: int
    """Voxels expanded over all searches."""


def _octile(a: NDArray[np.int64], b: NDArray[np.int64]) -> NDArray[np.float64]:
    d = np.sort(np.abs(a[:, None, :] - b[None, :, :]), axis=2)
    return np.asarray(SQRT3 * d[..., 0] + SQRT2 * (d[..., 1] - d[..., 0]) + (d[..., 2] - d[..., 1]))


def point_costs(
    cost: NDArray[np.float64],
    starts: NDArray[np.int64],
    goals: NDArray[np.int64],
    res_m: float,
    nearest: int | None = None,
) -> PointCosts:
    """All-points D*+ costs in metres (voxel costs x ``res_m``) on the cell-cost grid."""
    n_v = len(starts)
    points = np.concatenate([starts.reshape(-1, 3), goals.reshape(-1, 3)]).astype(np.int64)
    ids = voxel_ids(cost.shape, points)  # type: ignore[arg-type]
    labels, _ = components(cost, points, points[:0])
    n_p = len(points)
    out = np.full((n_p, n_p), np.inf)
    if nearest is None or nearest + 1 >= n_p - n_v:
        searches, expanded = _exact(cost, ids, labels, n_v, out)
    else:
        searches, expanded = _nearest(cost, ids, labels, points, n_v, nearest, out)
    np.fill_diagonal(out, 0.0)
    exact = np.isfinite(out)
    if not exact[n_v:].all() or not exact[:n_v, n_v:].all():
        _chain_bounds(out, labels, n_v)
    return PointCosts(out * res_m, exact, searches, expanded)


def _exact(
    cost: NDArray[np.float64],
    ids: NDArray[np.int64],
    labels: NDArray[np.int64],
    n_v: int,
    out: NDArray[np.float64],
) -> tuple[int, int]:
    searches = expanded = 0
    for region in np.unique(labels):
        members = np.flatnonzero(labels == region)
        sources = members[members >= n_v]
        if len(sources) == 0 or len(members) < 2:
            continue
        sub, e = multi_target_costs(cost, ids[sources], ids[members])
        out[np.ix_(members, sources)] = sub.T
        out[np.ix_(sources, members)] = sub
        searches += len(sources)
        expanded += e
    return searches, expanded


def _nearest(
    cost: NDArray[np.float64],
    ids: NDArray[np.int64],
    labels: NDArray[np.int64],
    points: NDArray[np.int64],
    n_v: int,
    nearest: int,
    out: NDArray[np.float64],
) -> tuple[int, int]:
    n_p = len(points)
    goals = np.arange(n_v, n_p)
    jobs: list[tuple[int, NDArray[np.int64]]] = []
    for p in range(n_p):
        k = 2 * nearest if p < n_v else nearest
        mates = goals[(labels[goals] == labels[p]) & (goals != p)]
        if len(mates) > k:
            mates = mates[np.argpartition(_octile(points[[p]], points[mates])[0], k)[:k]]
        if len(mates):
            jobs.append((p, mates))

    def run(job: tuple[int, NDArray[np.int64]]) -> int:
        src, tgt = job
        row, e = multi_target_costs(cost, ids[[src]], ids[tgt], threads=1)
        out[src, tgt] = row[0]
        out[tgt, src] = row[0]
        return e

    with ThreadPoolExecutor(max(1, os.cpu_count() or 1)) as pool:
        expanded = sum(pool.map(run, jobs))
        # clusters the nearest searches left apart (in one region of the grid): one search
        # from a point of each smaller cluster to every point of the region joins them
        known = np.isfinite(out) & ~np.eye(n_p, dtype=bool)
        _, cluster = connected_components(csr_matrix(known), directed=False)
        joins: list[tuple[int, NDArray[np.int64]]] = []
        for region in np.unique(labels):
            members = np.flatnonzero(labels == region)
            parts, sizes = np.unique(cluster[members], return_counts=True)
            for part in parts[np.argsort(-sizes)][1:]:
                src = int(members[cluster[members] == part][0])
                joins.append((src, members[members != src]))
        expanded += sum(pool.map(run, joins))
    return len(jobs) + len(joins), expanded


def _chain_bounds(out: NDArray[np.float64], labels: NDArray[np.int64], n_v: int) -> None:
    """Fill the missing entries (not start-start) with shortest chains over the exact ones."""
    known = np.isfinite(out) & ~np.eye(len(out), dtype=bool)
    graph = csr_matrix((out[known], np.nonzero(known)), shape=out.shape)
    chains = dijkstra(graph, directed=False)
    wanted = labels[:, None] == labels[None, :]
    wanted[:n_v, :n_v] = False
    fill = ~np.isfinite(out) & wanted & np.isfinite(chains)
    out[fill] = chains[fill]
