"""Regenerates docs/ring_swap.png: eight vehicles on a 6 m ring swap with the antipodal one.

Flown in process (sitl_sim.nmpc.fleet_loop: the avoiding NMPC on the RK4 plant, predictions
shared over a perfect radio), once with the separation constraint (d = 1 m) and once
without; top-down tracks, the closest approach in each title.
Run: ``.venv/bin/python scripts/ring_swap_figure.py [OUT.png]``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from sitl_sim.autopilot.reference import PathReference
from sitl_sim.nmpc.avoid_backend import AvoidOpenSolver
from sitl_sim.nmpc.fleet_loop import FleetRun, fly_fleet

VEHICLES = 8
RING_RADIUS_M = 6.0
ALTITUDE_M = 2.0
CRUISE_MPS = 1.0
SEPARATION_M = 1.0
STEPS = 340


def fly(avoid: bool) -> FleetRun:
    x0 = np.zeros((VEHICLES, 8))
    refs = []
    for i in range(VEHICLES):
        a = 2.0 * np.pi * i / VEHICLES
        start = np.array([RING_RADIUS_M * np.cos(a), RING_RADIUS_M * np.sin(a), ALTITUDE_M])
        goal = np.array([-start[0], -start[1], ALTITUDE_M])
        x0[i, 0:3] = start
        refs.append(PathReference(np.vstack([start, goal]), CRUISE_MPS))
    solvers = [AvoidOpenSolver() for _ in range(VEHICLES)]
    return fly_fleet(solvers, refs, x0, STEPS, SEPARATION_M, avoid=avoid)


def main(argv: list[str]) -> int:
    out = Path(argv[1]) if len(argv) > 1 else Path("docs/ring_swap.png")
    fig, axes = plt.subplots(1, 2, figsize=(10, 5), sharey=True)
    for ax, avoid in zip(axes, (False, True), strict=True):
        run = fly(avoid)
        for i in range(VEHICLES):
            track = run.states[:, i, 0:2]
            ax.plot(track[:, 0], track[:, 1], lw=1.2)
            ax.plot(*track[0], "o", ms=4, color="k")
        label = "avoidance on" if avoid else "avoidance off"
        ax.set_title(f"{label}: closest approach {run.min_separation_m():.2f} m")
        ax.set_aspect("equal")
        ax.set_xlabel("east (m)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("north (m)")
    fig.suptitle(f"Ring swap of {VEHICLES} vehicles, d = {SEPARATION_M:g} m (keep right)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
