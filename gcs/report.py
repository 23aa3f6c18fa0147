"""The flight report: per vehicle, what was planned and what was flown.

Flown tracks come from the link's recorded positions (GLOBAL_POSITION_INT in the world
frame). Clearance is measured as the planner measures it: distance from a point to the
nearest occupied voxel centre of the mission's VoxelWorld. Separation between two vehicles
is taken over the times either of them is away from its launch position, with both tracks
interpolated on the ground station's clock.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs.core.mission_build import route_length_m
from gcs.core.monitor import VehicleRun
from gcs.track import TrackSample
from gcs.world import OCCUPIED, VoxelWorld

_AWAY_FROM_PAD_M = 0.2
_SEPARATION_STEP_S = 0.02


@dataclass(frozen=True)
class FlownTrack:
    """One vehicle's recorded track after its mission started."""

    agent: str
    t_wall_s: NDArray[np.float64]
    p_world_m: NDArray[np.float64]
    """(n, 3) positions, world metres."""

    @staticmethod
    def of(agent: str, samples: Sequence[TrackSample], since_wall_s: float | None) -> FlownTrack:
        kept = [s for s in samples if since_wall_s is None or s.t_wall_s >= since_wall_s]
        t = np.array([s.t_wall_s for s in kept], dtype=np.float64)
        p = np.array([s.p_world_m for s in kept], dtype=np.float64).reshape(-1, 3)
        return FlownTrack(agent, t, p)

    @property
    def length_m(self) -> float:
        """Length of the flown polyline, metres."""
        if len(self.p_world_m) < 2:
            return 0.0
        return float(np.linalg.norm(np.diff(self.p_world_m, axis=0), axis=1).sum())


def min_clearance_m(world: VoxelWorld, points_m: NDArray[np.float64]) -> float:
    """Smallest distance from any point to an occupied voxel centre (inf if none)."""
    occupied = np.argwhere(world.occupancy == OCCUPIED)
    if len(occupied) == 0 or len(points_m) == 0:
        return math.inf
    from scipy.spatial import cKDTree

    centres = world.centres_m(occupied.astype(np.int64))
    d, _ = cKDTree(centres).query(points_m, k=1)
    return float(np.min(d))


def _away_interval(track: FlownTrack, pad_m: Sequence[float]) -> tuple[float, float] | None:
    away = np.linalg.norm(track.p_world_m - np.asarray(pad_m), axis=1) > _AWAY_FROM_PAD_M
    if not away.any():
        return None
    idx = np.flatnonzero(away)
    return float(track.t_wall_s[idx[0]]), float(track.t_wall_s[idx[-1]])


def min_separation_m(
    a: FlownTrack, pad_a: Sequence[float], b: FlownTrack, pad_b: Sequence[float]
) -> float:
    """Smallest distance between two vehicles while either is away from its launch pad."""
    if len(a.t_wall_s) < 2 or len(b.t_wall_s) < 2:
        return math.inf
    spans = [s for s in (_away_interval(a, pad_a), _away_interval(b, pad_b)) if s is not None]
    if not spans:
        return math.inf
    lo = max(min(s[0] for s in spans), a.t_wall_s[0], b.t_wall_s[0])
    hi = min(max(s[1] for s in spans), a.t_wall_s[-1], b.t_wall_s[-1])
    if hi < lo:
        return math.inf
    t = np.arange(lo, hi + _SEPARATION_STEP_S, _SEPARATION_STEP_S)
    pa = np.stack([np.interp(t, a.t_wall_s, a.p_world_m[:, k]) for k in range(3)], axis=1)
    pb = np.stack([np.interp(t, b.t_wall_s, b.p_world_m[:, k]) for k in range(3)], axis=1)
    return float(np.min(np.linalg.norm(pa - pb, axis=1)))


def vehicle_entry(run: VehicleRun, track: FlownTrack, world: VoxelWorld) -> dict[str, Any]:
    """The report entry of one vehicle (without separation)."""
    final = track.p_world_m[-1].tolist() if len(track.p_world_m) else None
    goal = run.goal.position_m if run.goal else None
    return {
        "agent": run.agent.id,
        "sysid": run.sysid,
        "goal": run.goal.id if run.goal else None,
        "goal_position_m": list(goal) if goal else None,
        "planned_cost": run.path.cost if run.path else None,
        "planned_length_m": run.path.length_m if run.path else None,
        "planned_route_length_m": route_length_m(run.mission.route_m) if run.mission else None,
        "flown_length_m": track.length_m,
        "flight_time_s": run.flight_time_s,
        "final_distance_to_goal_m": run.goal_distance_m if run.mission else None,
        "final_position_m": final,
        "landed_offset_m": (math.dist(final[:2], goal[:2]) if final and goal else None),
        "min_clearance_m": min_clearance_m(world, track.p_world_m),
        "goal_reached": run.goal_reached,
        "landed": run.landed,
        "crashed": run.crashed,
        "lost": run.lost,
    }


def build_report(
    runs: Sequence[VehicleRun],
    tracks: dict[str, FlownTrack],
    world: VoxelWorld,
    *,
    success: bool,
    reason: str,
    acceptance_radius_m: float,
) -> dict[str, Any]:
    """The report.json object."""
    entries = [vehicle_entry(r, tracks[r.agent.id], world) for r in runs]
    for entry, run in zip(entries, runs, strict=True):
        best, other = math.inf, None
        for run_b in runs:
            if run_b is run:
                continue
            d = min_separation_m(
                tracks[run.agent.id], run.agent.start_m, tracks[run_b.agent.id], run_b.agent.start_m
            )
            if d < best:
                best, other = d, run_b.agent.id
        entry["min_separation_m"] = best
        entry["nearest_vehicle"] = other
    return {
        "success": success,
        "reason": reason,
        "acceptance_radius_m": acceptance_radius_m,
        "assignment": {e["agent"]: e["goal"] for e in entries if e["goal"]},
        "vehicles": entries,
    }
