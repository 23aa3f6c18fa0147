"""Every feasible start delay of one vehicle at once, against the vehicles reserved so far.

A vehicle's flight is three phases on the common time grid: on its pad until its delay ``d``,
moving (its predicted track ``X(u)``, ``u = t - d`` from 0 to ``U``), then at rest at its
final point. Each reserved vehicle is the same three phases with a fixed delay (a parked one
is on its "pad" for ever). Two phases closer than the separation at times within the timing
window (``w`` samples of relative shift, see :mod:`gcs.planning.deconflict.conflicts`) forbid a set
of delays: moving against moving forbids ``d`` near ``t - u`` for each close pair of samples
(found with k-d trees), and each pad or final point forbids a half-line of delays. Moving
against a final point (a landing or a hover ends off its point) keeps the separation plus
the profile's ``rest_margin_m``; the rest (moving against moving: the timing window covers
it; pads and parked vehicles, where they were measured; two points at rest) the separation.
The smallest delay left is the vehicle's start delay; the work does not grow with how long
the vehicle would have to wait.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from gcs.planning.deconflict.conflicts import TOL_M

FloatArray = NDArray[np.float64]


@dataclass
class Phases:
    """One vehicle's flight as pad, moving samples and final point (sample units)."""

    name: str
    moving: FloatArray
    """(M, 3) positions at t = t0 + k, k = 0..M-1."""
    t0: int = 0
    """Sample at which it leaves its pad (its start delay); a parked vehicle never does."""
    parked: bool = False
    tree: cKDTree | None = field(default=None, repr=False)

    @property
    def pad(self) -> FloatArray:
        first: FloatArray = self.moving[0]
        return first

    @property
    def final(self) -> FloatArray:
        last: FloatArray = self.moving[-1]
        return last

    @property
    def end(self) -> int:
        """Sample at which it comes to rest."""
        return int(self.t0 + self.moving.shape[0] - 1)

    def kdtree(self) -> cKDTree:
        if self.tree is None:
            self.tree = cKDTree(self.moving)
        return self.tree


class DelaySearch:
    """The reserved vehicles and the delay search against them."""

    def __init__(self, separation_m: float, window: int, rest_margin_m: float = 0.0) -> None:
        self.r = separation_m - TOL_M
        self.r_rest = separation_m + rest_margin_m - TOL_M
        """Moving against a final point: the separation plus the error budget at rest."""
        self.w = window
        self.reserved: list[Phases] = []

    def reserve(self, phases: Phases) -> None:
        self.reserved.append(phases)

    def park(self, name: str, point_m: FloatArray) -> None:
        self.reserved.append(Phases(name, np.asarray(point_m, dtype=np.float64)[None], parked=True))

    def forbidden(
        self, track: Phases, max_k: int
    ) -> tuple[NDArray[np.bool_], list[str], list[Phases]]:
        """(bad (max_k + 1,): delay k forbidden; names of the vehicles that forbid k = 0;
        every reserved vehicle that forbids some delay)."""
        diff = np.zeros(max_k + 2, dtype=np.int64)
        blockers: list[str] = []
        involved: list[Phases] = []
        mine = track.kdtree()
        lo_box = track.moving.min(axis=0) - self.r_rest
        hi_box = track.moving.max(axis=0) + self.r_rest
        for other in self.reserved:
            olo, ohi = other.moving.min(axis=0), other.moving.max(axis=0)
            if (olo > hi_box).any() or (ohi < lo_box).any():
                continue
            lows, highs = self._intervals(track, mine, other, max_k)
            if lows.size == 0:
                continue
            lows = np.clip(lows, 0, max_k + 1)
            highs = np.clip(highs, -1, max_k)
            keep = lows <= highs
            lows, highs = lows[keep], highs[keep]
            if lows.size:
                involved.append(other)
            if lows.size and (lows <= 0).any():
                blockers.append(other.name)
            np.add.at(diff, lows, 1)
            np.add.at(diff, highs + 1, -1)
        bad: NDArray[np.bool_] = np.cumsum(diff[:-1]) > 0
        return bad, blockers, involved

    def _intervals(
        self, x: Phases, mine: cKDTree, o: Phases, max_k: int
    ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Forbidden delay intervals [low, high] (inclusive, samples) caused by ``o``."""
        r, w, big = self.r, self.w, max_k + 1
        u_end = x.moving.shape[0] - 1
        lows: list[NDArray[np.int64]] = []
        highs: list[NDArray[np.int64]] = []

        def add(lo: NDArray[np.int64] | int, hi: NDArray[np.int64] | int) -> None:
            lows.append(np.atleast_1d(np.asarray(lo, dtype=np.int64)))
            highs.append(np.atleast_1d(np.asarray(hi, dtype=np.int64)))

        def near_u(p: FloatArray) -> NDArray[np.int64]:
            return np.asarray(mine.query_ball_point(p, r), dtype=np.int64)

        if o.parked:
            near = bool(near_u(o.pad).size) or float(np.linalg.norm(x.pad - o.pad)) < r
            if near or float(np.linalg.norm(x.final - o.pad)) < r:
                add(0, big)
            return _cat(lows, highs)
        # moving against moving: d in [t0 + k - u - w, t0 + k - u + w]
        pairs = mine.sparse_distance_matrix(o.kdtree(), r, output_type="ndarray")
        if pairs.size:
            shift = o.t0 + pairs["j"].astype(np.int64) - pairs["i"].astype(np.int64)
            add(shift - w, shift + w)
        # my moving against its pad (t < o.t0) and its final point (t >= o.end)
        u_pad = near_u(o.pad)
        if u_pad.size:
            add(0, o.t0 + w - int(u_pad.min()))
        u_fin = np.asarray(mine.query_ball_point(o.final, self.r_rest), dtype=np.int64)
        if u_fin.size:
            add(o.end - w - int(u_fin.max()), big)
        # my pad (t < d) against its moving samples and its final point
        d_pad = np.linalg.norm(o.moving - x.pad, axis=1)
        k_pad = np.flatnonzero(d_pad < r)
        if k_pad.size:
            add(o.t0 + int(k_pad.min()) - w, big)
        if float(np.linalg.norm(x.pad - o.pad)) < r:
            add(0, big)
        if float(np.linalg.norm(x.pad - o.final)) < r:
            add(o.end - w, big)
        # my final point (t >= d + U) against its moving samples, its pad and its final point
        d_fin = np.linalg.norm(o.moving - x.final, axis=1)
        k_fin = np.flatnonzero(d_fin < self.r_rest)
        if k_fin.size:
            add(0, o.t0 + int(k_fin.max()) - u_end + w)
        if float(np.linalg.norm(x.final - o.pad)) < r:
            add(0, o.t0 + w - u_end)
        if float(np.linalg.norm(x.final - o.final)) < r:
            add(0, big)
        return _cat(lows, highs)


def _cat(
    lows: list[NDArray[np.int64]], highs: list[NDArray[np.int64]]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    if not lows:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty
    return np.concatenate(lows), np.concatenate(highs)
