"""OctoMap ``.bt`` files <-> dense occupancy grids, through the real OctoMap library.

Uses the ``octomap`` module of octomap-python. A ``.bt`` file stores a maximum-likelihood
tree: nodes are free or occupied, and space that holds no node is unknown. Reading fills a
grid voxel with the state of the OctoMap leaf that contains the voxel's centre (unknown when
no leaf does). Writing inserts every free and occupied voxel centre; unknown voxels are left
out of the tree, so they read back as unknown. The round trip is exact when the grid's
origin is a multiple of its resolution (OctoMap's voxel boundaries sit on multiples of the
resolution); otherwise each voxel lands in the OctoMap voxel that contains its centre.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs.errors import MapError
from gcs.mission.spec import Vec3

BT_HEADER = b"# Octomap OcTree binary file"


def _open_tree(path: Path) -> Any:
    import octomap

    if not path.is_file():
        raise MapError(f"{path}: map file does not exist")
    with path.open("rb") as fh:
        if not fh.read(len(BT_HEADER)).startswith(BT_HEADER):
            raise MapError(f"{path}: not an OctoMap binary (.bt) file")
    tree = octomap.OcTree(0.1)
    if not tree.readBinary(str(path).encode()):
        raise MapError(f"{path}: OctoMap could not read the file")
    return tree


def _leaves(tree: Any) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    centres: list[Any] = []
    sizes: list[float] = []
    occupied: list[bool] = []
    for leaf in tree.begin_leafs():
        centres.append(leaf.getCoordinate())
        sizes.append(leaf.getSize())
        occupied.append(bool(tree.isNodeOccupied(leaf)))
    if not centres:
        return np.zeros((0, 3)), np.zeros(0), np.zeros(0, dtype=bool)
    return (
        np.asarray(centres, dtype=np.float64),
        np.asarray(sizes, dtype=np.float64),
        np.asarray(occupied, dtype=bool),
    )


def read_bt_grid(
    path: str | Path, origin_m: Vec3, resolution_m: float, shape: tuple[int, int, int]
) -> NDArray[np.int8]:
    """Occupancy (0 free, 1 occupied, -1 unknown) of a grid sampled from a ``.bt`` file."""
    tree = _open_tree(Path(path))
    centres, sizes, occupied = _leaves(tree)
    grid = np.full(shape, -1, dtype=np.int8)
    if len(sizes) == 0:
        return grid
    origin = np.asarray(origin_m, dtype=np.float64)
    dims = np.asarray(shape)
    # voxel i is covered by a leaf when its centre lies in [c - s/2, c + s/2)
    lo = np.ceil((centres - sizes[:, None] / 2 - origin) / resolution_m - 0.5).astype(np.int64)
    hi = np.ceil((centres + sizes[:, None] / 2 - origin) / resolution_m - 0.5).astype(np.int64)
    lo = np.clip(lo, 0, dims)
    hi = np.clip(hi, 0, dims)
    keep = np.all(hi > lo, axis=1)
    lo, hi, occupied = lo[keep], hi[keep], occupied[keep]
    single = np.all(hi - lo == 1, axis=1)
    for state in (False, True):  # free first, so occupied wins on any overlap
        sel = single & (occupied == state)
        grid[lo[sel, 0], lo[sel, 1], lo[sel, 2]] = 1 if state else 0
        for a, b in zip(
            lo[~single & (occupied == state)], hi[~single & (occupied == state)], strict=True
        ):
            grid[a[0] : b[0], a[1] : b[1], a[2] : b[2]] = 1 if state else 0
    return grid


def write_bt_grid(
    path: str | Path, occupancy: NDArray[np.int8], origin_m: Vec3, resolution_m: float
) -> None:
    """Write a grid as a ``.bt`` file (free and occupied voxels; unknown ones left out)."""
    import octomap

    tree = octomap.OcTree(float(resolution_m))
    origin = np.asarray(origin_m, dtype=np.float64)
    # a hair off the exact centre keeps a point off OctoMap's voxel boundaries
    nudge = 1e-6 * resolution_m
    for state, flag in ((0, False), (1, True)):
        idx = np.argwhere(occupancy == state)
        if len(idx):
            pts = origin + (idx + 0.5) * resolution_m + nudge
            tree.updateNodes(np.ascontiguousarray(pts, dtype=np.float64), flag)
    tree.updateInnerOccupancy()
    if not tree.writeBinary(str(Path(path)).encode()):
        raise MapError(f"{path}: OctoMap could not write the file")
