"""D*+ costs between all points of a routing problem: agents' starts and goals.

One multi-target search per goal (:func:`gcs.planning.search.multi_target_costs`, the same
searches as the full cost matrix), towards every start and goal, never one search per pair.
D*+ edge costs are symmetric, so a goal's search also gives the costs from every start to it
and back: no search from a start is needed. Points in different connected regions of the
passable grid are unreachable without a search (:func:`gcs.planning.costmatrix.components`).
Start-to-start costs are never used by a route and stay ``inf``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcs.planning.costmatrix import components
from gcs.planning.search import multi_target_costs, voxel_ids


@dataclass(frozen=True)
class PointCosts:
    """Costs between all points (starts first, then goals), metres of D*+ cost."""

    cost_m: NDArray[np.float64]
    """(P, P); inf where unreachable (and between two starts)."""
    searches: int
    """Searches run (one per goal in a region with a start or another goal)."""
    expanded: int
    """Voxels expanded over all searches."""


def point_costs(
    cost: NDArray[np.float64], starts: NDArray[np.int64], goals: NDArray[np.int64], res_m: float
) -> PointCosts:
    """All-points D*+ costs in metres (voxel costs x ``res_m``) on the cell-cost grid."""
    n_v, n_g = len(starts), len(goals)
    points = np.concatenate([starts.reshape(-1, 3), goals.reshape(-1, 3)]).astype(np.int64)
    ids = voxel_ids(cost.shape, points)  # type: ignore[arg-type]
    labels, _ = components(cost, points, points[:0])
    out = np.full((n_v + n_g, n_v + n_g), np.inf)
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
    np.fill_diagonal(out, 0.0)
    return PointCosts(out * res_m, searches, expanded)
