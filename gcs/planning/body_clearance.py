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


def ground_z_m(world: VoxelWorld, points_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per point: top z of the highest occupied voxel of its column at or below it (-inf if
    none, or outside the grid)."""
    occ = world.occupancy == OCCUPIED
    nx, ny, nz = occ.shape
    res, origin = float(world.resolution_m), np.asarray(world.origin_m, dtype=np.float64)
    ijk = np.floor((points_m - origin) / res).astype(np.int64)
    out = np.full(len(points_m), -np.inf)
    inside = (ijk[:, 0] >= 0) & (ijk[:, 0] < nx) & (ijk[:, 1] >= 0) & (ijk[:, 1] < ny)
    levels = np.arange(nz)
    for n in np.flatnonzero(inside):
        column = occ[ijk[n, 0], ijk[n, 1]]
        tops = origin[2] + (levels + 1) * res
        below = column & (tops <= points_m[n, 2] + GROUND_SLACK_M)
        if below.any():
            out[n] = float(tops[below].max())
    return out


def centre_clearance_m(world: VoxelWorld, points_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per point: distance from the point to the nearest obstacle voxel's surface (closed
    cube; ground voxels under the point excluded), metres; inf with no obstacle."""
    pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    occupied = np.argwhere(world.occupancy == OCCUPIED)
    out = np.full(len(pts), np.inf)
    if len(occupied) == 0 or len(pts) == 0:
        return out
    from scipy.spatial import cKDTree

    res = float(world.resolution_m)
    lo = np.asarray(world.origin_m, dtype=np.float64) + occupied * res
    tree = cKDTree(lo + res / 2.0)
    half_diag = res * math.sqrt(3.0) / 2.0
    ground = ground_z_m(world, pts)
    top = lo[:, 2] + res
    d_centre, _ = tree.query(pts, k=1)
    radius = d_centre + half_diag + 1e-9
    todo = np.arange(len(pts))
    while len(todo):
        lists = tree.query_ball_point(pts[todo], r=radius[todo])
        again = []
        for n, cand in zip(todo, lists, strict=True):
            idx = np.asarray(cand, dtype=np.int64)
            idx = idx[top[idx] > ground[n] + GROUND_SLACK_M]
            if len(idx) == 0:
                if radius[n] > 1e6:
                    continue  # nothing but ground anywhere
                radius[n] *= 2.0
                again.append(n)
                continue
            gap = np.maximum(np.maximum(lo[idx] - pts[n], 0.0), pts[n] - (lo[idx] + res))
            best = float(np.sqrt((gap * gap).sum(axis=1)).min())
            if best + half_diag > radius[n] + 1e-9:  # a nearer cube may lie outside the ball
                radius[n] = best + half_diag + 1e-9
                again.append(n)
                continue
            out[n] = best
        todo = np.asarray(again, dtype=np.int64)
    return out


def body_clearance_m(
    world: VoxelWorld, points_m: NDArray[np.float64], body_radius_m: float
) -> NDArray[np.float64]:
    """Per point: distance from the body's surface to the nearest obstacle voxel's surface,
    metres (at or below 0: the body touches it, as the simulator's crash check says)."""
    return centre_clearance_m(world, points_m) - float(body_radius_m)
