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

import numpy as np
from numpy.typing import NDArray

from gcs.planning.kernels import kernel

SAMPLES_PER_VOXEL = 8


def path_length_m(voxels: NDArray[np.int64], resolution_m: float) -> float:
    """Length of the voxel-centre polyline, metres."""
    v = np.asarray(voxels, dtype=np.float64).reshape(-1, 3)
    return float(np.sum(np.linalg.norm(np.diff(v, axis=0), axis=1)) * resolution_m)


def path_clearance_m(voxels: NDArray[np.int64], clearance_m: NDArray[np.float32]) -> float:
    """Smallest clearance (distance to an occupied voxel centre) along the path, metres."""
    v = np.asarray(voxels, dtype=np.int64).reshape(-1, 3)
    return float(np.min(clearance_m[v[:, 0], v[:, 1], v[:, 2]])) if len(v) else float("inf")


def simplify_voxels(
    voxels: NDArray[np.int64], cost: NDArray[np.float64], clearance_m: NDArray[np.float32]
) -> NDArray[np.int64]:
    """The subset of path voxels kept as waypoints (always the first and the last)."""
    v = np.ascontiguousarray(np.asarray(voxels, dtype=np.int64).reshape(-1, 3))
    if len(v) <= 2:
        return v.copy()
    floor = path_clearance_m(v, clearance_m) - 1e-6
    raw_ids = np.unique((v[:, 0] * cost.shape[1] + v[:, 1]) * cost.shape[2] + v[:, 2])
    segment_ok = kernel("segment_ok")
    c = np.ascontiguousarray(cost, dtype=np.float64)
    clear = np.ascontiguousarray(clearance_m, dtype=np.float32)
    keep = [0]
    anchor = 0
    while anchor < len(v) - 1:
        best = anchor + 1
        for cand in range(anchor + 2, len(v)):
            if not segment_ok(c, clear, v[anchor], v[cand], float(floor), raw_ids):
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
