"""Vehicle-vehicle contact: two body spheres touch when their centres are at most two body
radii apart (``FlightSpec.body_radius_m``).

Pure geometry (numpy only), vectorised: one (n_own, n_all) distance computation per tick
for the vehicles a worker steps against every vehicle of the simulator. Taking part: every
vehicle not crashed (a wreck is out of the game: it only falls). Two vehicles that both
stand on the ground are not a collision (they were put there, e.g. on neighbouring pads);
a contact needs at least one of them in the air.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from sitl_sim.dynamics.plant import FloatArray

BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]

ABSENT = 0.0
"""State of a vehicle that does not take part (crashed, or not written yet)."""
ON_GROUND = 1.0
"""State of a vehicle standing on the ground."""
IN_AIR = 2.0
"""State of a flying vehicle."""


def contacts(
    own: IntArray, positions_m: FloatArray, states: FloatArray, body_radius_m: float
) -> list[tuple[int, int]]:
    """Pairs (i, j), i in ``own`` (indices into the fleet), j any other vehicle, whose body
    spheres touch; ``positions_m`` (n, 3) and ``states`` (n,) of the whole fleet."""
    if len(own) == 0 or len(positions_m) < 2:
        return []
    reach = 2.0 * body_radius_m
    diff = positions_m[own][:, None, :] - positions_m[None, :, :]
    close = np.einsum("ijk,ijk->ij", diff, diff) <= reach * reach
    present = states != ABSENT
    airborne = states == IN_AIR
    close &= present[own][:, None] & present[None, :]
    close &= airborne[own][:, None] | airborne[None, :]
    close[np.arange(len(own)), own] = False  # a vehicle does not touch itself
    rows, cols = np.nonzero(close)
    return [(int(own[r]), int(c)) for r, c in zip(rows, cols, strict=True)]


def collision_text(other_index: int, other_sysid: int) -> str:
    """What a crash by contact says (STATUSTEXT, run log, ground truth)."""
    return f"collision with vehicle {other_index} (sysid {other_sysid})"
