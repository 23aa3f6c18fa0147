"""Flyable waypoints from a voxel path: line-of-sight shortcuts that keep the path as safe.

A shortcut from waypoint a to a later voxel b of the raw path is taken only when every voxel
the straight segment touches (its closed cube, so edges and corners count) is passable, has a
clearance no smaller than the raw path's minimum clearance, and is either plain free space
(cell value 1: no risk, not unknown) or a voxel of the raw path itself. So the simplified
path never gets closer to an obstacle than the raw path did, and never enters a risk (or
unknown) voxel the raw path avoided. The first waypoint is the start voxel's centre, the
last the goal voxel's.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from gcs.planning.search_kernel import _find

SAMPLES_PER_VOXEL = 8


def path_length_m(voxels: NDArray[np.int64], resolution_m: float) -> float:
    """Length of the voxel-centre polyline, metres."""
    v = np.asarray(voxels, dtype=np.float64).reshape(-1, 3)
    return float(np.sum(np.linalg.norm(np.diff(v, axis=0), axis=1)) * resolution_m)


def path_clearance_m(voxels: NDArray[np.int64], clearance_m: NDArray[np.float32]) -> float:
    """Smallest clearance (distance to an occupied voxel centre) along the path, metres."""
    v = np.asarray(voxels, dtype=np.int64).reshape(-1, 3)
    return float(np.min(clearance_m[v[:, 0], v[:, 1], v[:, 2]])) if len(v) else float("inf")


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
                    if cv > 1.0 and _find(raw_ids, (i * ny + j) * nz + k) < 0:
                        return False
    return True


def simplify_voxels(
    voxels: NDArray[np.int64], cost: NDArray[np.float64], clearance_m: NDArray[np.float32]
) -> NDArray[np.int64]:
    """The subset of path voxels kept as waypoints (always the first and the last)."""
    v = np.asarray(voxels, dtype=np.int64).reshape(-1, 3)
    if len(v) <= 2:
        return v.copy()
    floor = path_clearance_m(v, clearance_m) - 1e-6
    raw_ids = np.unique((v[:, 0] * cost.shape[1] + v[:, 1]) * cost.shape[2] + v[:, 2])
    keep = [0]
    anchor = 0
    while anchor < len(v) - 1:
        best = anchor + 1
        for cand in range(anchor + 2, len(v)):
            if not _segment_ok(cost, clearance_m, v[anchor], v[cand], floor, raw_ids):
                break
            best = cand
        keep.append(best)
        anchor = best
    return v[keep]


def waypoints_m(
    voxels: NDArray[np.int64],
    cost: NDArray[np.float64],
    clearance_m: NDArray[np.float32],
    origin_m: tuple[float, float, float],
    resolution_m: float,
) -> list[tuple[float, float, float]]:
    """Simplified waypoints in world metres (voxel centres)."""
    kept = simplify_voxels(voxels, cost, clearance_m)
    origin = np.asarray(origin_m, dtype=np.float64)
    pts = origin + (kept.astype(np.float64) + 0.5) * resolution_m
    return [(float(x), float(y), float(z)) for x, y, z in pts]
