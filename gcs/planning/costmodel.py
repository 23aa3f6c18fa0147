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

import math

import numba
import numpy as np
from numpy.typing import NDArray

from gcs.mission.spec import PlannerSpec

REFERENCE_OCCUPIED_COST = 2e9
"""Cell value of an occupied voxel in the reference D*+ (``occupied = "reference"``)."""


@numba.njit(cache=True, nogil=True)
def _risk_kernel(occupied: NDArray[np.bool_], r: int, u: float) -> NDArray[np.float64]:
    nx, ny, nz = occupied.shape
    risk = np.zeros((nx, ny, nz), dtype=np.float64)
    table = np.zeros(3 * r * r + 1, dtype=np.float64)
    for d2 in range(3 * r * r + 1):
        table[d2] = math.floor(u / (d2 + 2.0))
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if not occupied[i, j, k] or _interior(occupied, i, j, k):
                    continue
                for a in range(max(0, i - r), min(nx, i + r + 1)):
                    for b in range(max(0, j - r), min(ny, j + r + 1)):
                        for c in range(max(0, k - r), min(nz, k + r + 1)):
                            v = table[(a - i) ** 2 + (b - j) ** 2 + (c - k) ** 2]
                            if v > risk[a, b, c]:
                                risk[a, b, c] = v
    return risk


@numba.njit(cache=True, nogil=True)
def _interior(occupied: NDArray[np.bool_], i: int, j: int, k: int) -> bool:
    """All 26 neighbours occupied or outside: such a voxel is never the nearest obstacle."""
    nx, ny, nz = occupied.shape
    for a in range(i - 1, i + 2):
        for b in range(j - 1, j + 2):
            for c in range(k - 1, k + 2):
                inside = 0 <= a < nx and 0 <= b < ny and 0 <= c < nz
                if inside and not occupied[a, b, c]:
                    return False
    return True


def risk_layer(
    occupancy: NDArray[np.int8], radius_vox: int, unknown_cost: float
) -> NDArray[np.float64]:
    """Risk value of every voxel (0 outside every obstacle's risk cube)."""
    occupied = np.ascontiguousarray(occupancy == 1)
    if radius_vox <= 0:
        return np.zeros(occupancy.shape, dtype=np.float64)
    return _risk_kernel(occupied, int(radius_vox), float(unknown_cost))  # type: ignore[no-any-return]


@numba.njit(cache=True, nogil=True)
def _cell_kernel(
    occ: NDArray[np.int8], r: int, u: float, occupied_value: float
) -> NDArray[np.float64]:
    """Cell values in one array: base value (1, U or occupied) plus the risk maximum."""
    nx, ny, nz = occ.shape
    cost = np.empty((nx, ny, nz), dtype=np.float64)
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                s = occ[i, j, k]
                cost[i, j, k] = occupied_value if s == 1 else (u if s == -1 else 1.0)
    table = np.zeros(3 * r * r + 1, dtype=np.float64)
    for d2 in range(3 * r * r + 1):
        table[d2] = math.floor(u / (d2 + 2.0))
    occupied = occ == 1
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if r == 0 or not occupied[i, j, k] or _interior(occupied, i, j, k):
                    continue
                for a in range(max(0, i - r), min(nx, i + r + 1)):
                    for b in range(max(0, j - r), min(ny, j + r + 1)):
                        for c in range(max(0, k - r), min(nz, k + r + 1)):
                            s = occ[a, b, c]
                            if s == 1:
                                continue
                            v = table[(a - i) ** 2 + (b - j) ** 2 + (c - k) ** 2]
                            v += u if s == -1 else 1.0
                            if v > cost[a, b, c]:
                                cost[a, b, c] = v
    return cost


def cell_costs(occupancy: NDArray[np.int8], planner: PlannerSpec) -> NDArray[np.float64]:
    """D*+ cell values, float64 (nx, ny, nz); inf where impassable (occupied, default mode)."""
    occupied_value = REFERENCE_OCCUPIED_COST if planner.occupied == "reference" else np.inf
    occ = np.ascontiguousarray(occupancy, dtype=np.int8)
    r = int(planner.risk_radius_vox)
    return _cell_kernel(occ, r, float(planner.unknown_cost), occupied_value)  # type: ignore[no-any-return]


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
