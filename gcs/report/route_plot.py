"""The figure of a route plan: a top view of the map (tallest obstacle per column), each
vehicle's route in its own colour with its goals numbered in visiting order, starts as
squares, unserved goals as red crosses. Matplotlib with the Agg backend: no display needed.

``python -m gcs.report.route_plot MISSION.toml OUT.png`` plans the routes mission and draws it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from gcs.mission.spec import Mission, load_mission
from gcs.planning.world import OCCUPIED, VoxelWorld
from gcs.routing.mission_plan import RoutePlan, plan_routes


def plot_routes(path: Path, mission: Mission, world: VoxelWorld, plan: RoutePlan) -> Path:
    """Draw and save the figure; returns its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 8))
    occ = world.occupancy == OCCUPIED
    height = np.where(occ.any(axis=2), occ.shape[2] - np.argmax(occ[:, :, ::-1], axis=2), 0)
    lo, res = world.origin_m, world.resolution_m
    extent = (lo[0], lo[0] + occ.shape[0] * res, lo[1], lo[1] + occ.shape[1] * res)
    ax.imshow(height.T * res, origin="lower", extent=extent, cmap="Greys", alpha=0.6)
    colours = plt.get_cmap("tab10")
    for r in plan.solution.routes:
        aid = plan.agents[r.vehicle]
        c = colours(r.vehicle % 10)
        start = mission.agents[r.vehicle].start_m
        ax.plot(start[0], start[1], "s", color=c, markersize=9, markeredgecolor="k")
        ax.annotate(aid, (start[0], start[1]), textcoords="offset points", xytext=(6, -12))
        xy = [start[:2]] + [w[:2] for leg in plan.legs[aid] for w in leg.waypoints_m[1:]]
        pts = np.array(xy)
        if len(pts) > 1:
            label = f"{aid}: {len(r.stops)} goals, ends {r.end_s:.0f} s"
            ax.plot(pts[:, 0], pts[:, 1], "-", color=c, linewidth=1.6, label=label)
        for k, s in enumerate(r.stops, start=1):
            g = mission.goals[s.goal].position_m
            ax.plot(g[0], g[1], "o", color=c, markersize=6, markeredgecolor="k")
            ax.annotate(str(k), (g[0], g[1]), textcoords="offset points", xytext=(4, 4), fontsize=7)
    for u in plan.solution.unserved:
        g = mission.goals[u.goal].position_m
        ax.plot(g[0], g[1], "x", color="red", markersize=10, markeredgewidth=2)
    sol = plan.solution
    ax.set_title(
        f"{mission.name}: routes ({sol.objective}), flight {sol.sum_flight_s:.0f} s, "
        f"makespan {sol.makespan_s:.0f} s"
    )
    ax.set_xlabel("x east, m")
    ax.set_ylabel("y north, m")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_aspect("equal")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main() -> None:
    """Plan a routes mission and draw its figure."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("mission", type=Path)
    ap.add_argument("out", type=Path)
    args = ap.parse_args()
    mission = load_mission(args.mission)
    world = VoxelWorld.from_spec(mission.world)
    print(plot_routes(args.out, mission, world, plan_routes(mission, world=world)))


if __name__ == "__main__":
    main()
