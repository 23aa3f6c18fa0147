"""Numba kernels of the D*+ cell values (see :mod:`gcs.planning.costmodel` for the model).

Called through :mod:`gcs.planning.kernels` (ahead-of-time built, or these JIT functions).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray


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
