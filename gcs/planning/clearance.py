"""Exact Euclidean distance from every voxel centre to the nearest occupied voxel centre.

The separable squared-distance transform of Felzenszwalb and Huttenlocher (lower envelope
of parabolas, one pass per axis), in numba, writing float32 in place: 4 bytes per voxel of
output and per-line buffers only (scipy's transform needs about 20 bytes per voxel).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gcs.planning.kernels import kernel


def clearance_grid(occupied: NDArray[np.bool_], resolution_m: float) -> NDArray[np.float32]:
    """Distance (m, float32) from each voxel centre to the nearest occupied one; inf if none."""
    occ = np.ascontiguousarray(occupied, dtype=np.bool_)
    out: NDArray[np.float32] = kernel("edt")(occ, float(resolution_m))
    return out
