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

SAMPLES_PER_VOXEL = 8
_OFFSETS = np.array(
    [(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)], dtype=np.int64
)


def path_length_m(voxels: NDArray[np.int64], resolution_m: float) -> float:
    """Length of the voxel-centre polyline, metres."""
    v = np.asarray(voxels, dtype=np.float64).reshape(-1, 3)
    return float(np.sum(np.linalg.norm(np.diff(v, axis=0), axis=1)) * resolution_m)


def path_clearance_m(voxels: NDArray[np.int64], clearance_m: NDArray[np.float32]) -> float:
    """Smallest clearance (distance to an occupied voxel centre) along the path, metres."""
    v = np.asarray(voxels, dtype=np.int64).reshape(-1, 3)
    return float(np.min(clearance_m[v[:, 0], v[:, 1], v[:, 2]])) if len(v) else float("inf")


class _SegmentCheck:
    def __init__(
        self, voxels: NDArray[np.int64], cost: NDArray[np.float64], clearance_m: NDArray[np.float32]
    ) -> None:
        self.cost = cost.reshape(-1)
        self.clearance = clearance_m.reshape(-1)
        self.cost_shape = cost.shape
        self.shape = np.asarray(cost.shape, dtype=np.int64)
        self.strides = np.array([cost.shape[1] * cost.shape[2], cost.shape[2], 1], dtype=np.int64)
        self.floor = path_clearance_m(voxels, clearance_m) - 1e-6
        self.raw_ids = np.unique(voxels @ self.strides)

    def crossed(self, a: NDArray[np.int64], b: NDArray[np.int64]) -> NDArray[np.int64]:
        """Flat ids of every voxel whose closed cube the segment between two centres touches.

        Candidates are the neighbours of the voxels of samples every 1/8 voxel; each is
        kept when the segment meets its cube (slab test, edges and corners included).
        """
        n = int(np.max(np.abs(b - a))) * SAMPLES_PER_VOXEL + 1
        t = np.linspace(0.0, 1.0, n)[:, None]
        p0 = a + 0.5
        d = (b - a).astype(np.float64)
        base = np.unique(np.floor(p0 + t * d).astype(np.int64) @ self.strides)
        base_vox = np.stack(np.unravel_index(base, self.cost_shape), axis=1)
        cand = (base_vox[:, None, :] + _OFFSETS[None, :, :]).reshape(-1, 3)
        cand = cand[np.all((cand >= 0) & (cand < self.shape), axis=1)]
        cand = np.unique(cand @ self.strides)
        vox = np.stack(np.unravel_index(cand, self.cost_shape), axis=1).astype(np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (vox - p0) / d
            t2 = (vox + 1.0 - p0) / d
        lo = np.where(
            d == 0, np.where((vox <= p0) & (p0 <= vox + 1.0), -np.inf, np.inf), np.minimum(t1, t2)
        )
        hi = np.where(
            d == 0, np.where((vox <= p0) & (p0 <= vox + 1.0), np.inf, -np.inf), np.maximum(t1, t2)
        )
        tmin = np.maximum(lo.max(axis=1), 0.0)
        tmax = np.minimum(hi.min(axis=1), 1.0)
        touched: NDArray[np.int64] = cand[tmin <= tmax + 1e-9]
        return touched

    def ok(self, a: NDArray[np.int64], b: NDArray[np.int64]) -> bool:
        """May the straight segment between two voxel centres replace the raw path?"""
        ids = self.crossed(a, b)
        c = self.cost[ids]
        if not np.all(np.isfinite(c)) or np.any(self.clearance[ids] < self.floor):
            return False
        extra = ids[c > 1.0]
        return len(extra) == 0 or bool(np.all(np.isin(extra, self.raw_ids)))


def simplify_voxels(
    voxels: NDArray[np.int64], cost: NDArray[np.float64], clearance_m: NDArray[np.float32]
) -> NDArray[np.int64]:
    """The subset of path voxels kept as waypoints (always the first and the last)."""
    v = np.asarray(voxels, dtype=np.int64).reshape(-1, 3)
    if len(v) <= 2:
        return v.copy()
    check = _SegmentCheck(v, cost, clearance_m)
    keep = [0]
    anchor = 0
    while anchor < len(v) - 1:
        best = anchor + 1
        for cand in range(anchor + 2, len(v)):
            if not check.ok(v[anchor], v[cand]):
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
