"""report.png: flown 3D trajectories with starts and goals, and a top view over the
obstacles (like the paper's Fig. 4). Matplotlib with the Agg backend: no display needed."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gcs.mission.spec import Mission
from gcs.planning.world import OCCUPIED, VoxelWorld
from gcs.report.flight import FlownTrack


def plot_report(
    path: Path,
    mission: Mission,
    world: VoxelWorld,
    tracks: Mapping[str, FlownTrack],
    planned_m: Mapping[str, Sequence[tuple[float, float, float]]],
    *,
    earlier_m: Mapping[str, Sequence[Sequence[tuple[float, float, float]]]] | None = None,
    dropped: set[str] | None = None,
    reassigned: set[str] | None = None,
    crashed: set[str] | None = None,
    closest: Mapping[str, Any] | None = None,
) -> Path:
    """Draw and save the figure; returns its path.

    Re-assignment: a lost or crashed vehicle's track ends with an X (``dropped``); a
    re-assigned vehicle's earlier planned routes are dotted, its new one dashed and bold.
    A crashed vehicle's contact (the end of its track) is circled in red and labelled;
    ``closest`` (report.json's ``separation``) marks where the two closest vehicles were at
    their minimum separation, with the distance between centres and between bodies."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(13, 6), dpi=110)
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    _top_view_obstacles(ax2, world)
    colours = plt.get_cmap("tab10")
    for n, agent in enumerate(mission.agents):
        c = colours(n % 10)
        track = tracks.get(agent.id)
        lost = agent.id in (dropped or set())
        if track is not None and len(track.p_world_m):
            p = track.p_world_m
            what = " (crashed)" if agent.id in (crashed or set()) else " (lost)"
            label = agent.id + (what if lost else "")
            ax3.plot(p[:, 0], p[:, 1], p[:, 2], color=c, lw=1.6, label=label)
            ax2.plot(p[:, 0], p[:, 1], color=c, lw=1.6, label=label)
            if lost:
                ax3.scatter([p[-1, 0]], [p[-1, 1]], [p[-1, 2]], color=c, marker="X", s=160)
                ax2.scatter([p[-1, 0]], [p[-1, 1]], color=c, marker="X", s=160, zorder=7,
                            edgecolors="black")  # fmt: skip
        earlier = (earlier_m or {}).get(agent.id, [])
        for route in earlier:
            q = np.asarray(route)
            ax2.plot(q[:, 0], q[:, 1], color=c, lw=0.8, ls=":", alpha=0.7)
        plan = planned_m.get(agent.id)
        if plan:
            q = np.asarray(plan)
            bold = bool(earlier) or agent.id in (reassigned or set())
            ax2.plot(q[:, 0], q[:, 1], color=c, lw=2.0 if bold else 0.8, ls="--",
                     alpha=1.0 if bold else 0.7,
                     label=f"{agent.id} re-assigned" if bold else None)  # fmt: skip
        sx, sy, sz = agent.start_m
        ax3.scatter([sx], [sy], [sz], color="black", s=25)
        ax2.scatter([sx], [sy], color="black", s=25, zorder=5)
    _mark_contacts(ax3, ax2, tracks, crashed or set())
    _mark_closest(ax3, ax2, closest)
    gx, gy, gz = (np.array([g.position_m[k] for g in mission.goals]) for k in range(3))
    ax3.scatter(gx, gy, gz, color="red", marker="*", s=140)
    ax2.scatter(gx, gy, color="red", marker="*", s=140, zorder=6)
    for g in mission.goals:
        ax2.annotate(g.id, g.position_m[:2], textcoords="offset points", xytext=(5, 5))
    lo, hi = mission.world.bounds_min_m, mission.world.bounds_max_m
    ax3.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), zlim=(lo[2], hi[2]))
    ax3.set(xlabel="x east [m]", ylabel="y north [m]", zlabel="z up [m]", title="Flown paths")
    ax2.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), aspect="equal")
    ax2.set(xlabel="x east [m]", ylabel="y north [m]", title="Top view (dashed: planned)")
    if ax2.get_legend_handles_labels()[0]:
        ax2.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def _mark_contacts(ax3: Any, ax2: Any, tracks: Mapping[str, FlownTrack], crashed: set[str]) -> None:
    for agent in sorted(crashed):
        track = tracks.get(agent)
        if track is None or not len(track.p_world_m):
            continue
        x, y, z = track.p_world_m[-1]
        ax3.scatter([x], [y], [z], s=420, facecolors="none", edgecolors="red", linewidths=2.0)
        ax2.scatter([x], [y], s=420, facecolors="none", edgecolors="red", linewidths=2.0,
                    zorder=8, label=f"{agent} crashed")  # fmt: skip
        ax2.annotate(f"{agent} crash", (x, y), textcoords="offset points", xytext=(8, -12),
                     color="red", fontsize=8)  # fmt: skip


def _mark_closest(ax3: Any, ax2: Any, closest: Mapping[str, Any] | None) -> None:
    if not closest or not closest.get("min_pair"):
        return
    x, y, z = closest["p_world_m"]
    a, b = closest["min_pair"]
    d, gap = closest["min_centre_distance_m"], closest["min_body_distance_m"]
    limit = closest.get("separation_m")
    colour = "magenta" if limit is None or d >= limit else "red"
    text = f"min separation {a}-{b}: {d:.2f} m centres, {gap:.2f} m bodies"
    ax3.scatter([x], [y], [z], marker="D", s=70, color=colour)
    ax2.scatter([x], [y], marker="D", s=70, color=colour, zorder=9, edgecolors="black",
                label=text)  # fmt: skip


def _top_view_obstacles(ax: object, world: VoxelWorld) -> None:
    occupied = world.occupancy == OCCUPIED
    walls_only = occupied[:, :, occupied.mean(axis=(0, 1)) < 0.9]  # drop floor/ceiling layers
    column = walls_only.any(axis=2).T
    nx, ny, _ = world.shape
    x0, y0, _ = world.origin_m
    r = world.resolution_m
    extent = (x0, x0 + nx * r, y0, y0 + ny * r)
    ax.imshow(  # type: ignore[attr-defined]
        column, origin="lower", extent=extent, cmap="Greys", vmin=0, vmax=1.6, alpha=0.8
    )
