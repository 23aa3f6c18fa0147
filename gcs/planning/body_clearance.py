"""Clearance of a vehicle's body from the voxel world, in the simulator's crash geometry.

A voxel is the closed cube ``origin + index * res .. + res`` (as in
``sitl_sim/dynamics/crash_check.py``); the distance from a point to it is the distance to the cube's
closest point; the body is a sphere of ``FlightSpec.body_radius_m`` around the centre. The
clearance of the body is that distance minus the radius (at or below 0: the body touches).
Voxels whose top is at or below the ground under the centre (the top of the highest occupied
voxel of the centre's column at or below it) are ground, not obstacles, exactly as the
crash check ignores them. Pure numpy/scipy (what reports read; the planner's voxel-centre
transform is :mod:`gcs.planning.clearance`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from gcs.planning.world import OCCUPIED, VoxelWorld

GROUND_SLACK_M = 1e-6


def _ground_level(world: VoxelWorld, points_m: NDArray[np.float64]) -> NDArray[np.int64]:
    """Per point: how many voxel layers are ground under it (the z index one above the
    highest occupied voxel of its column whose top is at or below it; 0 if none, or outside
    the grid). Voxels of a lower layer are ground for that point, not obstacles."""
    occ = world.occupancy == OCCUPIED
    nx, ny, nz = occ.shape
    res, origin = float(world.resolution_m), np.asarray(world.origin_m, dtype=np.float64)
    ijk = np.floor((points_m - origin) / res).astype(np.int64)
    out = np.zeros(len(points_m), dtype=np.int64)
    inside = (ijk[:, 0] >= 0) & (ijk[:, 0] < nx) & (ijk[:, 1] >= 0) & (ijk[:, 1] < ny)
    idx = np.flatnonzero(inside)
    if len(idx) == 0:
        return out
    tops = origin[2] + (np.arange(nz) + 1) * res
    below = occ[ijk[idx, 0], ijk[idx, 1]] & (tops[None, :] <= points_m[idx, 2:3] + GROUND_SLACK_M)
    has = below.any(axis=1)
    highest = nz - 1 - np.argmax(below[:, ::-1], axis=1)
    out[idx[has]] = highest[has] + 1
    return out


def ground_z_m(world: VoxelWorld, points_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per point: top z of the highest occupied voxel of its column at or below it (-inf if
    none, or outside the grid)."""
    level = _ground_level(world, np.asarray(points_m, dtype=np.float64).reshape(-1, 3))
    top = float(world.origin_m[2]) + level * float(world.resolution_m)
    return np.where(level > 0, top, -np.inf)


_NEAREST_K = 16
"""Cube centres looked at per point at once; a point whose nearest cube might lie beyond
them is settled by a growing ball search instead."""


def _box_distance_m(
    p_m: NDArray[np.float64], lo_m: NDArray[np.float64], res: float
) -> NDArray[np.float64]:
    """Distance from points (..., 3) to the closed cubes ``lo_m .. lo_m + res`` (..., 3)."""
    gap = np.maximum(np.maximum(lo_m - p_m, 0.0), p_m - (lo_m + res))
    out: NDArray[np.float64] = np.sqrt((gap * gap).sum(axis=-1))
    return out


def _clearance_one_layer(
    pts: NDArray[np.float64], lo: NDArray[np.float64], res: float
) -> NDArray[np.float64]:
    """Distance from each point to the nearest of the cubes ``lo`` (all obstacles for these
    points): the K nearest centres at once, then a growing ball for the points whose nearest
    cube may lie beyond them (its centre is within distance + half a diagonal)."""
    from scipy.spatial import cKDTree

    tree = cKDTree(lo + res / 2.0)
    half_diag = res * math.sqrt(3.0) / 2.0
    k = min(_NEAREST_K, len(lo))
    d_centre, nearest = tree.query(pts, k=k)
    d_centre, nearest = d_centre.reshape(len(pts), k), nearest.reshape(len(pts), k)
    best: NDArray[np.float64] = _box_distance_m(pts[:, None, :], lo[nearest], res).min(axis=1)
    settled = (k == len(lo)) | (best + half_diag <= d_centre[:, -1])
    for n in np.flatnonzero(~settled):
        cand = np.asarray(tree.query_ball_point(pts[n], r=best[n] + half_diag + 1e-9))
        best[n] = _box_distance_m(pts[n], lo[cand], res).min()
    return best


def centre_clearance_m(world: VoxelWorld, points_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per point: distance from the point to the nearest obstacle voxel's surface (closed
    cube; ground voxels under the point excluded), metres; inf with no obstacle.

    Points are grouped by how many layers are ground under them; each group is measured
    against the cubes of the layers above its ground only."""
    pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    occupied = np.argwhere(world.occupancy == OCCUPIED)
    out = np.full(len(pts), np.inf)
    if len(occupied) == 0 or len(pts) == 0:
        return out
    res = float(world.resolution_m)
    lo = np.asarray(world.origin_m, dtype=np.float64) + occupied * res
    level = _ground_level(world, pts)
    for layer in np.unique(level):
        group = np.flatnonzero(level == layer)
        cubes = lo[occupied[:, 2] >= layer]
        if len(cubes):
            out[group] = _clearance_one_layer(pts[group], cubes, res)
    return out


def body_clearance_m(
    world: VoxelWorld, points_m: NDArray[np.float64], body_radius_m: float
) -> NDArray[np.float64]:
    """Per point: distance from the body's surface to the nearest obstacle voxel's surface,
    metres (at or below 0: the body touches it, as the simulator's crash check says)."""
    return centre_clearance_m(world, points_m) - float(body_radius_m)
