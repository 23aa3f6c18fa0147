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

from gcs.mission.spec import Vec3
from gcs.planning.deconflict.conflicts import SAMPLE_DT_S, window_samples
from gcs.planning.deconflict.delays import DelaySearch, Phases
from gcs.planning.deconflict.predict import FlightLegs, Trajectory, predict
from gcs.planning.deconflict.profile import VehicleProfile

FloatArray = NDArray[np.float64]

Replanner = Callable[[str, FloatArray, float], FlightLegs | None]
"""(agent, points to keep away from (k, 3), distance m) -> new legs without delay, or None."""

DELAY_STEP_S = 0.2
"""Start delays are multiples of this, s."""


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


def _phases(name: str, traj: Trajectory) -> Phases:
    """The trajectory sampled from its start (delay 0) until it is at rest."""
    n = int(np.ceil(traj.end_s / SAMPLE_DT_S)) + 1
    return Phases(name, traj.at(SAMPLE_DT_S * np.arange(n, dtype=np.float64)))


@dataclass(frozen=True)
class _Obstacles:
    """What every planned vehicle must keep clear of: parked points and fixed flights."""

    parked_m: Mapping[str, Vec3]
    fixed: Mapping[str, Trajectory]


def _overflown_first(
    order: list[str], base: Mapping[str, Trajectory], separation_m: float
) -> list[str]:
    """The order with the vehicles whose pads most other tracks pass near going first."""
    tracks = {a: _phases(a, base[a]).moving for a in order}
    pads = {a: tracks[a][0] for a in order}
    count = {
        a: sum(
            1
            for b in order
            if b != a and float(np.linalg.norm(tracks[b] - pads[a], axis=1).min()) < separation_m
        )
        for a in order
    }
    return sorted(order, key=lambda a: -count[a])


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
    max_orders: int = 4,
    time_budget_s: float | None = None,
) -> Resolution:
    """Start delays (and re-planned paths) that keep every pair ``separation_m`` apart.

    ``parked_m``: vehicles that stay where they are the whole time (unassigned on their pads,
    or holding in the air): obstacles for everyone; ``fixed``: vehicles whose flights are not
    changed (flying on with their missions during a re-assignment). ``legs`` carry no start
    delays yet.
    """
    t_start = time.perf_counter()
    budget_s = time_budget_s if time_budget_s is not None else float("inf")
    base_traj = {a: predict(lg, profile) for a, lg in legs.items()}
    max_delay_s = 60.0 + sum(t.end_s for t in base_traj.values())
    longest = _longest_first(legs, profile)
    # overflown pads first (they must leave before the others pass), longest first, shortest
    queue = [_overflown_first(longest, base_traj, separation_m), longest, longest[::-1]]
    order = queue.pop(0)
    obstacles = _Obstacles(
        parked_m or {}, {a: predict(lg, profile) for a, lg in (fixed or {}).items()}
    )
    best: (
        tuple[tuple[int, float], dict[str, FlightLegs], list[Change], list[str], list[str]] | None
    ) = None
    tried = 0
    cache: dict[tuple[str, str], FlightLegs | None] = {}
    while tried < max_orders:
        tried += 1
        outcome = _one_order(
            order, legs, base_traj, profile, separation_m, obstacles, replan, max_delay_s,
            t_start + budget_s, cache,
        )  # fmt: skip
        final, changes, failed = outcome
        score = (len(failed), _makespan(final, base_traj))
        if best is None or score < best[0]:
            best = (score, final, changes, failed, list(order))
        if not failed or time.perf_counter() - t_start > budget_s:
            break
        if queue:
            order = queue.pop(0)
        else:  # the vehicles that failed in the best order so far go first
            worst, used = best[3], best[4]
            order = [*worst, *(a for a in used if a not in worst)]
            if order == used:
                break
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
    max_delay_s: float,
    deadline_s: float,
    replanned_cache: dict[tuple[str, str], FlightLegs | None],
) -> tuple[dict[str, FlightLegs], list[Change], list[str]]:
    search = DelaySearch(
        separation_m,
        window_samples(profile.timing_margin_s, SAMPLE_DT_S),
        profile.rest_margin_m,
    )
    for name, p in obstacles.parked_m.items():
        search.park(name, np.asarray(p, dtype=np.float64))
    for name, tr in obstacles.fixed.items():
        search.reserve(_phases(name, tr))
    max_k = int(max_delay_s / SAMPLE_DT_S)
    step = max(1, round(DELAY_STEP_S / SAMPLE_DT_S))
    final: dict[str, FlightLegs] = {}
    changes: list[Change] = []
    failed: list[str] = []
    for agent in order:
        lg, replanned = legs[agent], False
        track = _phases(agent, base_traj[agent])
        bad, blockers, involved = search.forbidden(track, max_k)
        k = _first_free(bad, step)
        if k is None and replan is not None and time.perf_counter() < deadline_s:
            # around the places where the others stand (pads, goals), else their whole tracks
            still = np.vstack([np.vstack([o.pad, o.final]) for o in involved])
            tracks = np.vstack([o.moving[:: max(1, round(0.2 / SAMPLE_DT_S))] for o in involved])
            for which, avoid in (("still", still), ("tracks", tracks)):
                key = (agent, which)  # one re-plan of each kind per vehicle, for every order
                if key not in replanned_cache:
                    dist = separation_m + profile.timing_margin_s
                    replanned_cache[key] = replan(agent, avoid, dist)
                new = replanned_cache[key]
                if new is None:
                    continue
                alt = _phases(agent, predict(new, profile))
                k = _first_free(search.forbidden(alt, max_k)[0], step)
                if k is not None:
                    lg, track, replanned = new, alt, True
                    break
        if k is None:
            failed.append(agent)
            final[agent] = lg
            search.reserve(track)
            continue
        final[agent] = dataclasses.replace(lg, start_delay_s=round(k * SAMPLE_DT_S, 3))
        if k > 0 or replanned:
            names = tuple(blockers) or tuple(o.name for o in involved)
            changes.append(Change(agent, round(k * SAMPLE_DT_S, 3), replanned, names))
        search.reserve(Phases(agent, track.moving, t0=k))
    return final, changes, failed


def _makespan(final: Mapping[str, FlightLegs], base: Mapping[str, Trajectory]) -> float:
    return max((lg.start_delay_s + base[a].end_s for a, lg in final.items()), default=0.0)


def _first_free(bad: NDArray[np.bool_], step: int) -> int | None:
    """The smallest multiple of step whose delay is not forbidden."""
    free = np.flatnonzero(~bad[::step])
    return int(free[0]) * step if free.size else None
