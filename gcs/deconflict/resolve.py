"""Resolution of conflicts: prioritised planning with start delays, re-planning in space.

Why prioritised planning (Erdmann & Lozano-Perez): vehicles are planned one after another,
each keeping clear of the predicted trajectories of those before it. Timing first: the
vehicle keeps its D*+ path and waits on its pad (a start delay: the safe place to wait) until
its whole flight, its wait on the pad included, stays ``separation_m`` (plus the timing
margin) from every vehicle planned before it, and from the unassigned vehicles that stay on
their pads. When no delay works (head-on in a corridor, vehicles swapping places, a goal
that an earlier vehicle blocks), its path is re-planned in space around the tracks of the
vehicles it meets, and timed again. A failed vehicle goes first in the next order tried
(randomised restarts of the order help prioritised planning, which is incomplete); the order
that leaves the fewest vehicles unresolved wins. It is fast (one prediction and a few
vectorised checks per candidate) and keeps the D*+ paths, which conflict-based search would
not guarantee at this cost for 32 vehicles.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcs.deconflict.conflicts import SAMPLE_DT_S, reach_m, too_close, window_samples
from gcs.deconflict.predict import FlightLegs, Trajectory, predict
from gcs.deconflict.profile import VehicleProfile
from gcs.mission import Vec3

FloatArray = NDArray[np.float64]

Replanner = Callable[[str, FloatArray, float], FlightLegs | None]
"""(agent, points to keep away from (k, 3), distance m) -> new legs without delay, or None."""

DELAY_STEP_S = 0.5
"""Start delays tried are multiples of this, s."""


@dataclass(frozen=True)
class Change:
    """What the resolution changed for one vehicle, and for whom."""

    agent: str
    start_delay_s: float
    replanned: bool
    because_of: tuple[str, ...]
    """Vehicles whose predicted tracks the original plan of this one came too close to."""

    def describe(self) -> str:
        """One line, e.g. "A2: start delay 3.5 s (for A1)"."""
        what = []
        if self.replanned:
            what.append("path re-planned around " + ", ".join(self.because_of))
        if self.start_delay_s > 0:
            what.append(f"start delay {self.start_delay_s:.1f} s")
        why = "" if self.replanned else " (for " + ", ".join(self.because_of) + ")"
        return f"{self.agent}: " + "; ".join(what) + why


@dataclass(frozen=True)
class Resolution:
    """The result of :func:`resolve`."""

    legs: dict[str, FlightLegs]
    """Final legs of every vehicle (start delays set, re-planned paths)."""
    trajectories: dict[str, Trajectory]
    changes: tuple[Change, ...]
    unresolved: tuple[str, ...]
    """Vehicles for which no order, delay or re-plan was found (flown as first planned)."""
    order: tuple[str, ...]
    orders_tried: int


class _Grid:
    """Reserved tracks on the common time grid."""

    def __init__(self, steps: int, dt_s: float) -> None:
        self.steps, self.dt = steps, dt_s
        self.names: list[str] = []
        self.points = np.zeros((0, steps, 3))
        self.box_lo = np.zeros((0, 3))
        self.box_hi = np.zeros((0, 3))

    def add(self, name: str, points: FloatArray) -> None:
        self.names.append(name)
        self.points = np.concatenate([self.points, points[None]])
        self.box_lo = np.vstack([self.box_lo, points.min(axis=0)])
        self.box_hi = np.vstack([self.box_hi, points.max(axis=0)])


def _track(traj: Trajectory, steps: int, dt_s: float) -> FloatArray:
    times = dt_s * np.arange(steps, dtype=np.float64)
    return traj.at(times)


def _shifted(base: FloatArray, k: int) -> FloatArray:
    """The track delayed by k samples (waiting at its first point meanwhile)."""
    if k <= 0:
        return base
    out = np.empty_like(base)
    out[:k] = base[0]
    out[k:] = base[: base.shape[0] - k]
    return out


class _Timing:
    """Start-delay search of one vehicle against the reserved tracks."""

    def __init__(self, grid: _Grid, sep_m: float, margin_s: float) -> None:
        self.grid, self.sep = grid, sep_m
        self.w = window_samples(margin_s, grid.dt)

    def blockers(self, track: FloatArray, reach: FloatArray | None = None) -> list[int]:
        """Reserved tracks this one comes too close to."""
        g = self.grid
        if not g.names:
            return []
        reach = reach_m(track, self.w) if reach is None else reach
        pad = self.sep + float(reach.max())
        lo, hi = track.min(axis=0) - pad, track.max(axis=0) + pad
        near = np.flatnonzero(((g.box_lo <= hi) & (g.box_hi >= lo)).all(axis=1))
        if near.size == 0:
            return []
        bad = too_close(track, reach, g.points[near], self.sep, self.w)
        return [int(near[i]) for i in np.flatnonzero(bad)]

    def earliest(self, base: FloatArray, max_delay_s: float) -> tuple[int, list[int]] | None:
        """Smallest delay (samples) with no blocker, and the blockers at delay 0."""
        step = max(1, round(DELAY_STEP_S / self.grid.dt))
        reach = reach_m(base, self.w)
        first = self.blockers(base, reach)
        if not first:
            return 0, []
        last = int(max_delay_s / self.grid.dt)
        for k in range(step, last + 1, step):
            if not self.blockers(_shifted(base, k), _shifted(reach, k)):
                return k, first
        return None


@dataclass(frozen=True)
class _Obstacles:
    """What every planned vehicle must keep clear of: parked points and fixed flights."""

    parked_m: Mapping[str, Vec3]
    fixed: Mapping[str, Trajectory]


def _longest_first(legs: Mapping[str, FlightLegs], profile: VehicleProfile) -> list[str]:
    return sorted(legs, key=lambda a: -predict(legs[a], profile).end_s)


def resolve(
    legs: Mapping[str, FlightLegs],
    profile: VehicleProfile,
    separation_m: float,
    *,
    parked_m: Mapping[str, Vec3] | None = None,
    fixed: Mapping[str, FlightLegs] | None = None,
    replan: Replanner | None = None,
    max_orders: int = 6,
    time_budget_s: float = 0.8,
) -> Resolution:
    """Start delays (and re-planned paths) that keep every pair ``separation_m`` apart.

    ``parked_m``: vehicles that stay where they are the whole time (unassigned on their pads,
    or holding in the air): obstacles for everyone; ``fixed``: vehicles whose flights are not
    changed (flying on with their missions during a re-assignment). ``legs`` carry no start
    delays yet.
    """
    t_start = time.perf_counter()
    base_traj = {a: predict(lg, profile) for a, lg in legs.items()}
    longest = max((t.end_s for t in base_traj.values()), default=0.0)
    max_delay_s = max(30.0, 1.5 * longest * max(1, len(legs)) ** 0.5 + 10.0)
    steps = int(np.ceil((longest * 2 + max_delay_s + 10.0) / SAMPLE_DT_S)) + 1
    order = _longest_first(legs, profile)
    obstacles = _Obstacles(
        parked_m or {}, {a: predict(lg, profile) for a, lg in (fixed or {}).items()}
    )
    best: tuple[int, dict[str, FlightLegs], list[Change], list[str], list[str]] | None = None
    tried = 0
    while tried < max_orders:
        tried += 1
        outcome = _one_order(
            order, legs, base_traj, profile, separation_m, obstacles, replan, steps, max_delay_s
        )  # fmt: skip
        final, changes, failed = outcome
        if best is None or len(failed) < best[0]:
            best = (len(failed), final, changes, failed, list(order))
        if not failed or time.perf_counter() - t_start > time_budget_s:
            break
        order = [*failed, *(a for a in order if a not in failed)]
    assert best is not None
    _, final, changes, failed, used = best
    trajs = {a: predict(lg, profile) for a, lg in final.items()}
    return Resolution(final, trajs, tuple(changes), tuple(failed), tuple(used), tried)


def _one_order(
    order: list[str],
    legs: Mapping[str, FlightLegs],
    base_traj: Mapping[str, Trajectory],
    profile: VehicleProfile,
    separation_m: float,
    obstacles: _Obstacles,
    replan: Replanner | None,
    steps: int,
    max_delay_s: float,
) -> tuple[dict[str, FlightLegs], list[Change], list[str]]:
    grid = _Grid(steps, SAMPLE_DT_S)
    for name, p in obstacles.parked_m.items():
        grid.add(name, np.tile(np.asarray(p, dtype=np.float64), (steps, 1)))
    for name, tr in obstacles.fixed.items():
        grid.add(name, _track(tr, steps, SAMPLE_DT_S))
    timing = _Timing(grid, separation_m, profile.timing_margin_s)
    final: dict[str, FlightLegs] = {}
    changes: list[Change] = []
    failed: list[str] = []
    for agent in order:
        base = _track(base_traj[agent], steps, SAMPLE_DT_S)
        found = timing.earliest(base, max_delay_s)
        lg, replanned = legs[agent], False
        blockers = timing.blockers(base)
        if found is None and replan is not None:
            avoid = grid.points[blockers][:, :: max(1, round(0.2 / SAMPLE_DT_S))].reshape(-1, 3)
            new = replan(agent, avoid, separation_m + profile.timing_margin_s)
            if new is not None:
                track = _track(predict(new, profile), steps, SAMPLE_DT_S)
                found = timing.earliest(track, max_delay_s)
                if found is not None:
                    lg, base, replanned = new, track, True
        names = tuple(grid.names[i] for i in blockers)
        if found is None:
            failed.append(agent)
            final[agent] = lg
            grid.add(agent, base)
            continue
        k = found[0]
        final[agent] = dataclasses.replace(lg, start_delay_s=k * SAMPLE_DT_S)
        if k > 0 or replanned:
            changes.append(Change(agent, k * SAMPLE_DT_S, replanned, names))
        grid.add(agent, _shifted(base, k))
    return final, changes, failed
