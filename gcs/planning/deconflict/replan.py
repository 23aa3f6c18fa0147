"""Re-planning one vehicle in space: the D*+ search again, with the voxels near other
vehicles' predicted tracks made impassable (its own start and goal stay reachable)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import distance_transform_edt

from gcs.mission.spec import Vec3
from gcs.planning.plan_types import PathPlan
from gcs.planning.search import astar_pairs, voxel_ids, voxel_indices
from gcs.planning.simplify import path_clearance_m, path_length_m, waypoints_m
from gcs.planning.world import VoxelWorld

FloatArray = NDArray[np.float64]


def blocked_near(world: VoxelWorld, points_m: FloatArray, distance_m: float) -> NDArray[np.bool_]:
    """Voxels whose centre may lie within distance_m of one of the points."""
    mask = np.zeros(world.shape, dtype=bool)
    if points_m.size == 0:
        return mask
    idx = np.floor((points_m - np.asarray(world.origin_m)) / world.resolution_m).astype(np.int64)
    inside = ((idx >= 0) & (idx < np.asarray(world.shape))).all(axis=1)
    idx = idx[inside]
    if idx.size == 0:
        return mask
    r = max(1, math.ceil(distance_m / world.resolution_m))
    lo = np.maximum(idx.min(axis=0) - r, 0)
    hi = np.minimum(idx.max(axis=0) + r + 1, np.asarray(world.shape))
    sub = np.zeros(tuple(int(v) for v in hi - lo), dtype=bool)
    local = idx - lo
    sub[local[:, 0], local[:, 1], local[:, 2]] = True
    mask[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]] = distance_transform_edt(~sub) <= r
    return mask


def replan_path(
    world: VoxelWorld,
    cost: NDArray[np.float64],
    path: PathPlan,
    avoid_m: FloatArray,
    distance_m: float,
    keep_m: tuple[Vec3, ...] = (),
) -> PathPlan | None:
    """The agent's path again, keeping ``distance_m`` from every point of ``avoid_m``;
    the voxels near its own start, goal and ``keep_m`` are never blocked. None: no path."""
    blocked = blocked_near(world, avoid_m, distance_m)
    ends = np.array([path.voxels[0], path.voxels[-1]], dtype=np.int64)
    own = [world.centres_m(ends), np.asarray(keep_m, dtype=np.float64).reshape(-1, 3)]
    free = blocked_near(world, np.vstack(own), distance_m)
    c2 = cost.copy()
    c2[blocked & ~free] = np.inf
    src = voxel_ids(world.shape, ends[:1])
    dst = voxel_ids(world.shape, ends[1:])
    costs, found, _ = astar_pairs(c2, src, dst, threads=1)
    if not np.isfinite(costs[0]) or found[0].size == 0:
        return None
    vox = voxel_indices(world.shape, found[0])
    clearance = world.clearance_m()
    return dataclasses.replace(
        path,
        cost=float(costs[0]),
        voxels=tuple((int(a), int(b), int(c)) for a, b, c in vox),
        waypoints_m=tuple(waypoints_m(vox, c2, clearance, world.origin_m, world.resolution_m)),
        length_m=path_length_m(vox, world.resolution_m),
        min_clearance_m=path_clearance_m(vox, clearance),
    )
