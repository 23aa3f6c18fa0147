"""Numba kernels of the line-of-sight check (see :mod:`gcs.planning.simplify` for the rule).

Called through :mod:`gcs.planning.kernels` (ahead-of-time built, or these JIT functions).
"""

from __future__ import annotations

import numba
import numpy as np

from gcs.planning.search_kernel import find_sorted


@numba.njit(cache=True, nogil=True)
def _touches(v0, v1, v2, p0, d):  # type: ignore[no-untyped-def]
    """Does the segment p0 + t d, t in [0, 1], meet the closed unit cube at (v0, v1, v2)?"""
    tmin, tmax = 0.0, 1.0
    for ax in range(3):
        lo = (v0, v1, v2)[ax]
        if d[ax] == 0.0:
            if p0[ax] < lo or p0[ax] > lo + 1.0:
                return False
            continue
        t1 = (lo - p0[ax]) / d[ax]
        t2 = (lo + 1.0 - p0[ax]) / d[ax]
        tmin = max(tmin, min(t1, t2))
        tmax = min(tmax, max(t1, t2))
    return tmin <= tmax + 1e-9


@numba.njit(cache=True, nogil=True)
def _segment_ok(cost, clearance, a, b, floor, raw_ids):  # type: ignore[no-untyped-def]
    """Every voxel the segment between centres a and b touches is an allowed voxel.

    Candidates are the 27-neighbourhoods of the voxels of samples every 1/8 voxel; a
    candidate the segment touches must be passable, keep the clearance floor and be plain
    free space (cell value 1) or a voxel of the raw path (raw_ids, sorted).
    """
    nx, ny, nz = cost.shape
    p0 = np.empty(3)
    d = np.empty(3)
    span = 0
    for ax in range(3):
        p0[ax] = a[ax] + 0.5
        d[ax] = b[ax] - a[ax]
        span = max(span, abs(b[ax] - a[ax]))
    n = span * 8 + 1
    last = (-9, -9, -9)
    for s in range(n):
        t = s / (n - 1) if n > 1 else 0.0
        c = (
            int(np.floor(p0[0] + t * d[0])),
            int(np.floor(p0[1] + t * d[1])),
            int(np.floor(p0[2] + t * d[2])),
        )
        if c == last:
            continue
        last = c
        for i in range(c[0] - 1, c[0] + 2):
            for j in range(c[1] - 1, c[1] + 2):
                for k in range(c[2] - 1, c[2] + 2):
                    if i < 0 or i >= nx or j < 0 or j >= ny or k < 0 or k >= nz:
                        continue
                    if not _touches(i, j, k, p0, d):
                        continue
                    cv = cost[i, j, k]
                    if not cv < np.inf or clearance[i, j, k] < floor:
                        return False
                    if cv > 1.0 and find_sorted(raw_ids, (i * ny + j) * nz + k) < 0:
                        return False
    return True
