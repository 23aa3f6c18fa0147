"""The voxel world: a dense occupancy grid built from a mission's WorldSpec.

Occupancy is int8 of shape (nx, ny, nz): 0 free, 1 occupied, -1 unknown. Voxel (i, j, k)
has its centre at ``origin_m + (index + 0.5) * resolution_m`` where ``origin_m`` is the
world's ``bounds_min_m``. Obstacles are rasterised so that a voxel is occupied when its
centre lies inside the (closed) obstacle, the same test mission validation uses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from gcs.mission.spec import INSIDE_TOL_M, Box, Cylinder, Obstacle, PlannerSpec, Vec3, WorldSpec

FREE = 0
OCCUPIED = 1
UNKNOWN = -1

Index3 = tuple[int, int, int]


@dataclass
class VoxelWorld:
    """Dense occupancy grid with its placement in the world frame."""

    occupancy: NDArray[np.int8]
    """(nx, ny, nz) int8: 0 free, 1 occupied, -1 unknown."""
    origin_m: Vec3
    """World position of the grid's lower corner (the WorldSpec's bounds_min_m), metres."""
    resolution_m: float
    """Voxel edge length, metres."""
    _clearance: NDArray[np.float32] | None = field(default=None, repr=False)
    _costs: dict[tuple[str, int, float], NDArray[np.float64]] = field(
        default_factory=dict, repr=False
    )

    @property
    def shape(self) -> Index3:
        """Grid size (nx, ny, nz) in voxels."""
        nx, ny, nz = self.occupancy.shape
        return (int(nx), int(ny), int(nz))

    @classmethod
    def from_spec(cls, spec: WorldSpec) -> VoxelWorld:
        """Build the grid: the OctoMap (if any) first, obstacles rasterised on top."""
        if spec.map_path is not None:
            from gcs.planning.octomap_io import read_bt_grid

            occ = read_bt_grid(spec.map_path, spec.bounds_min_m, spec.resolution_m, spec.shape)
        else:
            occ = np.zeros(spec.shape, dtype=np.int8)
        world = cls(occ, spec.bounds_min_m, spec.resolution_m)
        for obs in spec.obstacles:
            world._paint(world.occupancy, obs)
        return world

    def axis_centres(self, axis: int) -> NDArray[np.float64]:
        """Voxel-centre coordinates along one axis, computed as WorldSpec.voxel_center does."""
        n = self.occupancy.shape[axis]
        return self.origin_m[axis] + (np.arange(n, dtype=np.float64) + 0.5) * self.resolution_m

    def _range(self, axis: int, lo: float, hi: float) -> slice:
        """Voxels along an axis whose centre c satisfies lo <= c <= hi (as a slice)."""
        c = self.axis_centres(axis)
        idx = np.flatnonzero((lo - INSIDE_TOL_M <= c) & (c <= hi + INSIDE_TOL_M))
        return slice(int(idx[0]), int(idx[-1]) + 1) if len(idx) else slice(0, 0)

    def obstacle_mask(self, obs: Obstacle) -> NDArray[np.bool_]:
        """Voxels whose centre lies inside an obstacle."""
        mask = np.zeros(self.occupancy.shape, dtype=bool)
        self._paint(mask, obs)
        return mask

    def _paint(self, grid: NDArray[np.bool_] | NDArray[np.int8], obs: Obstacle) -> None:
        """Set every voxel whose centre lies inside the obstacle to 1 / True."""
        if isinstance(obs, Box):
            sx, sy, sz = (self._range(a, obs.min_m[a], obs.max_m[a]) for a in range(3))
            grid[sx, sy, sz] = 1
            return
        assert isinstance(obs, Cylinder)
        (cx, cy), r = obs.center_m, obs.radius_m
        sx = self._range(0, cx - r, cx + r)
        sy = self._range(1, cy - r, cy + r)
        sz = self._range(2, obs.z_m[0], obs.z_m[1])
        dx = self.axis_centres(0)[sx] - cx
        dy = self.axis_centres(1)[sy] - cy
        disc = np.hypot(dx[:, None], dy[None, :]) <= r + INSIDE_TOL_M
        view = grid[sx, sy, sz]
        view[disc] = 1

    def voxel_of(self, p_world_m: Vec3) -> Index3:
        """Index of the voxel containing a point: floor((p - origin) / resolution)."""
        i, j, k = (
            math.floor((v - o) / self.resolution_m)
            for v, o in zip(p_world_m, self.origin_m, strict=True)
        )
        return (i, j, k)

    def voxel_center(self, index: Index3) -> Vec3:
        """World centre of a voxel: origin + (index + 0.5) * resolution."""
        x, y, z = (
            o + (i + 0.5) * self.resolution_m for i, o in zip(index, self.origin_m, strict=True)
        )
        return (x, y, z)

    def centres_m(self, voxels: NDArray[np.int64]) -> NDArray[np.float64]:
        """World centres of an (n, 3) array of voxel indices."""
        origin = np.asarray(self.origin_m, dtype=np.float64)
        return origin + (np.asarray(voxels, dtype=np.float64) + 0.5) * self.resolution_m

    def index_in_bounds(self, index: Index3) -> bool:
        """True when a voxel index lies inside the grid."""
        return all(0 <= i < n for i, n in zip(index, self.shape, strict=True))

    def in_bounds(self, p_world_m: Vec3) -> bool:
        """True when the point's voxel lies inside the grid."""
        return self.index_in_bounds(self.voxel_of(p_world_m))

    def state_of(self, index: Index3) -> int:
        """Occupancy of a voxel (0 free, 1 occupied, -1 unknown)."""
        return int(self.occupancy[index])

    def clearance_m(self) -> NDArray[np.float32]:
        """Distance from each voxel centre to the nearest occupied voxel centre, metres.

        inf everywhere when the grid holds no occupied voxel. Cached; call
        :meth:`invalidate` after editing ``occupancy``.
        """
        if self._clearance is None:
            from gcs.planning.clearance import clearance_grid

            self._clearance = clearance_grid(self.occupancy == OCCUPIED, self.resolution_m)
        return self._clearance

    def cell_costs(self, planner: PlannerSpec) -> NDArray[np.float64]:
        """D*+ cell values of this grid for a planner (:func:`gcs.planning.costmodel.cell_costs`).

        Cached per cost model, because every re-assignment in flight plans on the same world
        again; callers must not write to the array (copy it first). Call :meth:`invalidate`
        after editing ``occupancy``.
        """
        key = (planner.occupied, int(planner.risk_radius_vox), float(planner.unknown_cost))
        found = self._costs.get(key)
        if found is None:
            from gcs.planning.costmodel import cell_costs

            found = self._costs[key] = cell_costs(self.occupancy, planner)
        return found

    def invalidate(self) -> None:
        """Drop cached derived layers (after the occupancy changed)."""
        self._clearance = None
        self._costs.clear()

    def save_npz(self, path: str | Path, cell_cost: NDArray[np.float64]) -> None:
        """Write ``cell_cost``, ``occupancy``, ``origin_m`` and ``resolution_m`` to a .npz."""
        np.savez_compressed(
            path,
            cell_cost=np.asarray(cell_cost, dtype=np.float64),
            occupancy=self.occupancy.astype(np.int8),
            origin_m=np.asarray(self.origin_m, dtype=np.float64),
            resolution_m=np.float64(self.resolution_m),
        )
