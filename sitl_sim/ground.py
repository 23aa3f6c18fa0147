"""Ground model: launch pads at the start positions, the world floor elsewhere.

Each vehicle starts landed on a launch pad at its start position: within ``PAD_RADIUS_M``
of a pad's (x, y) the ground is at the pad's z (the start z); everywhere else it is the
world floor, the z of the mission's ``bounds_min_m`` (or the lowest start without a
mission). Landing descends until the plant's ground contact stops the vehicle. The
simulator gives each vehicle a model with its own pad only: pads are not in the planner's
map, so another vehicle's pad must not be an invisible obstacle.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sitl_sim.plant import FloatArray

PAD_RADIUS_M = 0.5
"""Horizontal radius of a launch pad around a start position, m."""


class GroundModel:
    """Ground height under any (x, y)."""

    def __init__(self, floor_z_m: float, pads_m: Sequence[Sequence[float]]) -> None:
        self.floor_z_m = float(floor_z_m)
        self.pads_m = np.asarray(pads_m, dtype=np.float64).reshape(-1, 3)

    def height_m(self, x_m: float, y_m: float) -> float:
        """Ground z under a point: the highest pad within PAD_RADIUS_M, else the floor."""
        if self.pads_m.size == 0:
            return self.floor_z_m
        d2 = (self.pads_m[:, 0] - x_m) ** 2 + (self.pads_m[:, 1] - y_m) ** 2
        near = d2 <= PAD_RADIUS_M * PAD_RADIUS_M
        if not near.any():
            return self.floor_z_m
        return float(max(self.floor_z_m, self.pads_m[near, 2].max()))

    def heights_m(self, positions_m: FloatArray) -> FloatArray:
        """Ground z under each of (n, 3) positions."""
        out = np.full(len(positions_m), self.floor_z_m)
        for i, p in enumerate(positions_m):
            out[i] = self.height_m(float(p[0]), float(p[1]))
        return out
