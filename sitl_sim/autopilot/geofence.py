"""Geofence geometry, PX4's way: a box at the mission's world bounds and the breach predictor.

The fence of a vehicle is the world box (x east, y north, z up) shrunk by the body radius, so
that a vehicle whose centre stays inside keeps its whole body inside the world. Its bottom is
the world floor less :data:`FLOOR_TOLERANCE_M`: vehicles stand, take off and land on the floor
and must not trip the fence there. PX4's GF_PREDICT checks where the vehicle would stop rather
than where it is; here that is the current position plus the current velocity times the
braking time at MPC_ACC_HOR (``p + v * |v| / (2 a)``, the braking distance along the velocity).
Pure: numbers in, numbers and reasons out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sitl_sim.dynamics.plant import FloatArray

GF_ACTION_NONE = 0
GF_ACTION_WARN = 1
GF_ACTION_HOLD = 2
GF_ACTION_RTL = 3
GF_ACTION_TERMINATE = 4
GF_ACTION_LAND = 5
"""GF_ACTION values, PX4's meanings (geofence_result.GF_ACTION_*)."""

FLOOR_TOLERANCE_M = 1.0
"""How far below the world floor the fence's bottom is, m (the floor is where vehicles stand)."""
MAX_ALT_NO_FENCE_M = 1000.0
"""Without a world there is no fence; targets more than this above home are still refused, m."""
_AXES = ("x", "y", "z")


@dataclass(frozen=True)
class BoxFence:
    """An inclusion box in world metres (x east, y north, z up)."""

    lo_m: tuple[float, float, float]
    hi_m: tuple[float, float, float]

    @classmethod
    def from_world(
        cls,
        bounds_min_m: tuple[float, float, float],
        bounds_max_m: tuple[float, float, float],
        body_radius_m: float,
    ) -> BoxFence:
        """The fence of a world: its bounds less the body radius, the floor less a tolerance."""
        r = float(body_radius_m)
        lo = (bounds_min_m[0] + r, bounds_min_m[1] + r, bounds_min_m[2] - FLOOR_TOLERANCE_M)
        hi = (bounds_max_m[0] - r, bounds_max_m[1] - r, bounds_max_m[2] - r)
        return cls(lo, hi)

    def violation(self, p_m: FloatArray) -> str | None:
        """Why ``p_m`` is outside the fence (the first axis found), or None when inside."""
        for i, axis in enumerate(_AXES):
            value = float(p_m[i])
            if not math.isfinite(value):
                return f"{axis} not finite"
            if value > self.hi_m[i]:
                what = "above the top" if axis == "z" else f"{axis} beyond the fence"
                return f"{what} ({value:.1f} > {self.hi_m[i]:.1f} m)"
            if value < self.lo_m[i]:
                what = "below the bottom" if axis == "z" else f"{axis} beyond the fence"
                return f"{what} ({value:.1f} < {self.lo_m[i]:.1f} m)"
        return None

    def contains(self, p_m: FloatArray) -> bool:
        """True when ``p_m`` is inside the fence (its faces included)."""
        return self.violation(p_m) is None

    def clamp(self, p_m: FloatArray) -> FloatArray:
        """The point of the fence nearest to ``p_m`` (``p_m`` itself when inside)."""
        return np.clip(np.asarray(p_m, dtype=np.float64), self.lo_m, self.hi_m)


def predicted_stop_m(p_m: FloatArray, v_mps: FloatArray, accel_mps2: float) -> FloatArray:
    """Where the vehicle would stop braking at ``accel_mps2``: ``p + v * |v| / (2 a)``."""
    v = np.asarray(v_mps, dtype=np.float64)
    speed = float(np.linalg.norm(v))
    horizon_s = speed / (2.0 * max(accel_mps2, 1e-3))
    return np.asarray(p_m, dtype=np.float64) + v * horizon_s
