"""The D*+ cost model: per-voxel cell values with the risk layer, edge costs, path costs.

Exactly as the reference D*+ (see shared/reference/dstar-plus.md), in voxel units:

- free voxel 1, unknown voxel U (``PlannerSpec.unknown_cost``);
- risk layer: every voxel in the (2r+1)^3 cube around an occupied voxel gets
  ``floor(U / (i^2 + j^2 + k^2 + 2))`` for the offset (i, j, k); the maximum over obstacles
  wins; a free voxel in the zone costs risk + 1, an unknown one U + risk;
- edge between 26-neighbours a and b: ``(1 + (c_a + c_b) / 2) * |step|``.

One deliberate difference: occupied voxels are impassable (cell value inf) by default. With
``PlannerSpec.occupied == "reference"`` they cost 2e9 as in the C++ reference, which never
removes them from the graph (so a path may cross a wall when nothing else exists).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gcs.mission.spec import PlannerSpec
from gcs.planning.kernels import kernel

FREE_COST_PER_M = 2.0
"""D*+ cost of an edge through free space per unit of its length, ``1 + (1 + 1) / 2``: the
least any edge costs per unit of length, so a path's cost over this bounds its length."""

REFERENCE_OCCUPIED_COST = 2e9
"""Cell value of an occupied voxel in the reference D*+ (``occupied = "reference"``)."""


def risk_layer(
    occupancy: NDArray[np.int8], radius_vox: int, unknown_cost: float
) -> NDArray[np.float64]:
    """Risk value of every voxel (0 outside every obstacle's risk cube)."""
    occupied = np.ascontiguousarray(occupancy == 1)
    if radius_vox <= 0:
        return np.zeros(occupancy.shape, dtype=np.float64)
    risk: NDArray[np.float64] = kernel("risk_layer")(occupied, int(radius_vox), float(unknown_cost))
    return risk


def cell_costs(occupancy: NDArray[np.int8], planner: PlannerSpec) -> NDArray[np.float64]:
    """D*+ cell values, float64 (nx, ny, nz); inf where impassable (occupied, default mode)."""
    occupied_value = REFERENCE_OCCUPIED_COST if planner.occupied == "reference" else np.inf
    occ = np.ascontiguousarray(occupancy, dtype=np.int8)
    r = int(planner.risk_radius_vox)
    cost: NDArray[np.float64] = kernel("cell_costs")(
        occ, r, float(planner.unknown_cost), float(occupied_value)
    )
    return cost


def edge_cost(c_a: float, c_b: float, step_vox: float) -> float:
    """Cost of one step between neighbouring voxels with cell values c_a and c_b."""
    return (1.0 + (c_a + c_b) / 2.0) * step_vox


def path_cost(cost: NDArray[np.float64], voxels: NDArray[np.int64]) -> float:
    """D*+ cost of a voxel path, summed from the current cell values."""
    v = np.asarray(voxels, dtype=np.int64).reshape(-1, 3)
    if len(v) < 2:
        return 0.0
    c = cost[v[:, 0], v[:, 1], v[:, 2]]
    steps = np.sqrt(np.sum(np.diff(v, axis=0) ** 2, axis=1))
    return float(np.sum((1.0 + (c[:-1] + c[1:]) / 2.0) * steps))
