"""Ground model: the world's height map, launch pads at the start positions, the world floor.

The ground under a point (x, y, z) is the highest of:

- the top of the highest OCCUPIED voxel of the world column under (x, y) whose top is at or
  below z (a roof the vehicle is over is ground; a ceiling, bridge or lintel above it is not);
- the vehicle's launch pad, within ``PAD_RADIUS_M`` of its start (x, y), at the start z,
  when the pad is at or below z;
- the world floor, the z of the mission's ``bounds_min_m`` (or the lowest start without a
  mission).

Landing descends until the plant's ground contact stops the vehicle, so landing on a roof is
a landing. The crash checker (:mod:`sitl_sim.dynamics.crash_check`) ignores exactly the voxels whose
top is at or below this ground height, so a vehicle whose centre is over the street while
its body overlaps a roof edge still crashes, and one resting on a roof does not. The
simulator gives each vehicle a model with its own pad only: pads are not in the planner's
map, so another vehicle's pad must not be an invisible obstacle. The height map itself is
built once per world (:class:`HeightMap`) and shared by every vehicle of a worker; a query
is a few index computations and one array lookup.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from gcs.planning.world import OCCUPIED, VoxelWorld
from sitl_sim.dynamics.plant import FloatArray

PAD_RADIUS_M = 0.5
"""Horizontal radius of a launch pad around a start position, m."""
GROUND_SLACK_M = 1e-6
"""A surface this little above a point still counts as below it, m (float rounding)."""


class HeightMap:
    """Tops of the occupied voxels of a VoxelWorld, column by column, below any height."""

    def __init__(self, world: VoxelWorld) -> None:
        occupied = world.occupancy == OCCUPIED
        nz = occupied.shape[2]
        levels = np.arange(nz, dtype=np.int32)
        # below[i, j, k]: index of the highest occupied voxel at or under voxel k, else -1
        marked = np.where(occupied, levels[None, None, :], -1)
        self._below: npt.NDArray[np.int32] = np.maximum.accumulate(marked, axis=2).astype(np.int32)
        self._origin = tuple(float(c) for c in world.origin_m)
        self._res = float(world.resolution_m)
        self._shape = occupied.shape
        self.any_occupied = bool(occupied.any())

    def top_below_m(self, x_m: float, y_m: float, z_m: float = math.inf) -> float | None:
        """Top z of the highest occupied voxel under (x, y) whose top is at or below z_m,
        or None (no such voxel, or (x, y) outside the grid)."""
        if not self.any_occupied:
            return None
        ox, oy, oz = self._origin
        res = self._res
        i = math.floor((x_m - ox) / res)
        j = math.floor((y_m - oy) / res)
        nx, ny, nz = self._shape
        if not (0 <= i < nx and 0 <= j < ny):
            return None
        # voxel k's top is oz + (k + 1) res: at or below z for k <= (z - oz) / res - 1
        if math.isinf(z_m):
            k = nz - 1
        else:
            k = min(nz - 1, math.floor((z_m + GROUND_SLACK_M - oz) / res) - 1)
        if k < 0:
            return None
        top = int(self._below[i, j, k])
        return None if top < 0 else oz + (top + 1) * res


class GroundModel:
    """Ground height under any point of one vehicle (its own pad, the height map, the floor)."""

    def __init__(
        self,
        floor_z_m: float,
        pads_m: Sequence[Sequence[float]],
        height_map: HeightMap | None = None,
    ) -> None:
        self.floor_z_m = float(floor_z_m)
        self.pads_m = np.asarray(pads_m, dtype=np.float64).reshape(-1, 3)
        self._pads = [(float(p[0]), float(p[1]), float(p[2])) for p in self.pads_m]
        self.height_map = height_map

    def attach(self, height_map: HeightMap) -> None:
        """Use the world's height map from now on (built after the vehicles heartbeat)."""
        self.height_map = height_map

    def height_m(self, x_m: float, y_m: float, z_m: float = math.inf) -> float:
        """Ground z under (x, y) at or below z_m: pad, roof or floor, whichever is highest."""
        ground = self.floor_z_m
        for px, py, pz in self._pads:
            near = (px - x_m) ** 2 + (py - y_m) ** 2 <= PAD_RADIUS_M * PAD_RADIUS_M
            if near and pz <= z_m + GROUND_SLACK_M:
                ground = max(ground, pz)
        if self.height_map is not None:
            top = self.height_map.top_below_m(x_m, y_m, z_m)
            if top is not None:
                ground = max(ground, top)
        return ground

    def heights_m(self, positions_m: FloatArray) -> FloatArray:
        """Ground z under each of (n, 3) positions (each at or below its own z)."""
        out = np.empty(len(positions_m))
        for i, p in enumerate(positions_m):
            out[i] = self.height_m(float(p[0]), float(p[1]), float(p[2]))
        return out
