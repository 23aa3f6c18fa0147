"""The flight report: per vehicle, what was planned and what was flown.

Flown tracks come from the link's recorded positions (GLOBAL_POSITION_INT in the world
frame). Clearance is measured in the simulator's crash geometry
(:mod:`gcs.planning.body_clearance`):
from the body's surface (sphere of ``body_radius_m``) to the nearest occupied voxel's surface
(closed cube), ground under the vehicle excluded; at or below 0 the body touched. Separation
between two vehicles is taken over the times either of them is away from its launch
position, with both tracks interpolated on the ground station's clock, and stated both
between centres and between bodies (centre distance minus two body radii).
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
from gcs.planning.body_clearance import body_clearance_m
from gcs.planning.world import VoxelWorld
from gcs.track import TrackSample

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


def min_clearance_m(
    world: VoxelWorld, points_m: NDArray[np.float64], body_radius_m: float = 0.0
) -> float:
    """Smallest distance from the body (a sphere of ``body_radius_m`` around any point) to an
    occupied voxel's surface (inf if none; at or below 0: touched)."""
    if len(points_m) == 0:
        return math.inf
    return float(np.min(body_clearance_m(world, np.asarray(points_m), body_radius_m)))


@dataclass(frozen=True)
class Closest:
    """Where two tracks came closest: centre distance, when, and both centres."""

    distance_m: float
    t_wall_s: float
    p_a_m: tuple[float, float, float]
    p_b_m: tuple[float, float, float]


def _away_interval(track: FlownTrack, pad_m: Sequence[float]) -> tuple[float, float] | None:
    away = np.linalg.norm(track.p_world_m - np.asarray(pad_m), axis=1) > _AWAY_FROM_PAD_M
    if not away.any():
        return None
    idx = np.flatnonzero(away)
    return float(track.t_wall_s[idx[0]]), float(track.t_wall_s[idx[-1]])


def closest_approach(
    a: FlownTrack, pad_a: Sequence[float], b: FlownTrack, pad_b: Sequence[float]
) -> Closest | None:
    """Where two vehicles' centres came closest while either was away from its launch pad
    (None when they never flew at the same time)."""
    if len(a.t_wall_s) < 2 or len(b.t_wall_s) < 2:
        return None
    spans = [s for s in (_away_interval(a, pad_a), _away_interval(b, pad_b)) if s is not None]
    if not spans:
        return None
    lo = max(min(s[0] for s in spans), a.t_wall_s[0], b.t_wall_s[0])
    hi = min(max(s[1] for s in spans), a.t_wall_s[-1], b.t_wall_s[-1])
    if hi < lo:
        return None
    t = np.arange(lo, hi + _SEPARATION_STEP_S, _SEPARATION_STEP_S)
    pa = np.stack([np.interp(t, a.t_wall_s, a.p_world_m[:, k]) for k in range(3)], axis=1)
    pb = np.stack([np.interp(t, b.t_wall_s, b.p_world_m[:, k]) for k in range(3)], axis=1)
    d = np.linalg.norm(pa - pb, axis=1)
    k = int(np.argmin(d))
    p_a = (float(pa[k, 0]), float(pa[k, 1]), float(pa[k, 2]))
    p_b = (float(pb[k, 0]), float(pb[k, 1]), float(pb[k, 2]))
    return Closest(float(d[k]), float(t[k]), p_a, p_b)


def min_separation_m(
    a: FlownTrack, pad_a: Sequence[float], b: FlownTrack, pad_b: Sequence[float]
) -> float:
    """Smallest distance between two vehicles' centres while either is away from its pad."""
    c = closest_approach(a, pad_a, b, pad_b)
    return math.inf if c is None else c.distance_m


def vehicle_entry(
    run: VehicleRun, track: FlownTrack, world: VoxelWorld, body_radius_m: float = 0.0
) -> dict[str, Any]:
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
        "min_clearance_m": min_clearance_m(world, track.p_world_m, body_radius_m),
        "goal_reached": run.goal_reached,
        "landed": run.landed,
        "crashed": run.crashed,
        "crash_reason": run.crash_text,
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
    outcome: str | None = None,
    body_radius_m: float = 0.0,
    separation_m: float | None = None,
) -> dict[str, Any]:
    """The report.json object.

    Per vehicle: ``min_clearance_m`` (body surface to voxel surface), ``min_separation_m``
    (= ``min_centre_separation_m``, between centres) and ``min_body_separation_m`` (between
    bodies) to its ``nearest_vehicle``. ``separation``: the minimum of every pair, and the
    overall one with when and where it happened."""
    entries = [vehicle_entry(r, tracks[r.agent.id], world, body_radius_m) for r in runs]
    pairs = separation_pairs(runs, tracks)
    for entry, run in zip(entries, runs, strict=True):
        best, other = math.inf, None
        for (a, b), c in pairs.items():
            if run.agent.id in (a, b) and c.distance_m < best:
                best, other = c.distance_m, b if a == run.agent.id else a
        entry["min_separation_m"] = best
        entry["min_centre_separation_m"] = best
        entry["min_body_separation_m"] = best - 2.0 * body_radius_m
        entry["nearest_vehicle"] = other
    return {
        "outcome": outcome if outcome is not None else ("success" if success else "failed"),
        "success": success,
        "reason": reason,
        "acceptance_radius_m": acceptance_radius_m,
        "body_radius_m": body_radius_m,
        "assignment": {e["agent"]: e["goal"] for e in entries if e["goal"]},
        "vehicles": entries,
        "separation": separation_summary(pairs, body_radius_m, separation_m),
    }


def separation_pairs(
    runs: Sequence[VehicleRun], tracks: dict[str, FlownTrack]
) -> dict[tuple[str, str], Closest]:
    """The closest approach of every pair of vehicles that flew at the same time."""
    out: dict[tuple[str, str], Closest] = {}
    for i, ra in enumerate(runs):
        for rb in runs[i + 1 :]:
            a, b = ra.agent.id, rb.agent.id
            c = closest_approach(tracks[a], ra.agent.start_m, tracks[b], rb.agent.start_m)
            if c is not None:
                out[(a, b)] = c
    return out


def separation_summary(
    pairs: dict[tuple[str, str], Closest], body_radius_m: float, separation_m: float | None
) -> dict[str, Any]:
    """report.json's ``separation``: per pair and overall, between centres and bodies."""
    r2 = 2.0 * body_radius_m

    def one(c: Closest) -> dict[str, Any]:
        mid = [round((x + y) / 2.0, 4) for x, y in zip(c.p_a_m, c.p_b_m, strict=True)]
        return {
            "min_centre_distance_m": c.distance_m,
            "min_body_distance_m": c.distance_m - r2,
            "t_wall_s": c.t_wall_s,
            "p_world_m": mid,
        }

    out: dict[str, Any] = {
        "separation_m": separation_m,
        "pairs": {f"{a}-{b}": one(c) for (a, b), c in sorted(pairs.items())},
        "min_pair": None,
    }
    if pairs:
        (a, b), c = min(pairs.items(), key=lambda kv: kv[1].distance_m)
        out.update(min_pair=[a, b], **one(c))
        if separation_m is not None:
            out["violations"] = sorted(
                f"{x}-{y}" for (x, y), k in pairs.items() if k.distance_m < separation_m
            )
    return out
