"""Crash detection: the body sphere of a vehicle touching an occupied voxel.

A voxel is the closed cube ``origin + index * res .. + res``; the sphere (centre p, radius
``FlightSpec.body_radius_m``) touches it when the cube's closest point lies within the
radius. Voxels outside the grid are free (ground contact is the plant's job). Voxels whose
top is at or below the vehicle's ground height (:mod:`sitl_sim.dynamics.ground`: the height map
under
its centre, at or below the centre) are ignored, so a vehicle resting on a roof does not
crash into the roof it stands on, while one whose centre is over the street and whose body
overlaps a roof edge, or that touches a wall from the side, does.
"""

from __future__ import annotations

import math

import numpy as np

from gcs.planning.world import OCCUPIED, VoxelWorld
from sitl_sim.dynamics.ground import GROUND_SLACK_M
from sitl_sim.dynamics.plant import FloatArray


class CrashChecker:
    """Sphere-versus-occupancy test on a VoxelWorld."""

    def __init__(self, world: VoxelWorld, body_radius_m: float) -> None:
        self.world = world
        self.radius_m = float(body_radius_m)
        self._occupied = world.occupancy == OCCUPIED
        self._origin = np.asarray(world.origin_m, dtype=np.float64)
        self._res = float(world.resolution_m)
        self._shape = np.asarray(world.shape)
        self.any_occupied = bool(self._occupied.any())

    def touched_voxel(self, p_m: FloatArray, ground_z_m: float) -> tuple[int, int, int] | None:
        """An occupied voxel the body touches, or None."""
        if not self.any_occupied:
            return None
        r, res = self.radius_m, self._res
        lo = np.floor((p_m - r - self._origin) / res).astype(int)
        hi = np.floor((p_m + r - self._origin) / res).astype(int)
        lo = np.maximum(lo, 0)
        hi = np.minimum(hi, self._shape - 1)
        if (hi < lo).any():
            return None
        block = self._occupied[lo[0] : hi[0] + 1, lo[1] : hi[1] + 1, lo[2] : hi[2] + 1]
        if not block.any():
            return None
        for idx in np.argwhere(block):
            voxel = lo + idx
            cube_lo = self._origin + voxel * res
            cube_hi = cube_lo + res
            if cube_hi[2] <= ground_z_m + GROUND_SLACK_M:
                continue
            closest = np.clip(p_m, cube_lo, cube_hi)
            if math.dist(closest.tolist(), p_m.tolist()) <= r:
                return (int(voxel[0]), int(voxel[1]), int(voxel[2]))
        return None
