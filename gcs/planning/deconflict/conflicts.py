"""Conflicts: two predicted bodies closer than the separation at the same time.

Trajectories are sampled on one time grid (:class:`Samples`); every pair is checked at once
with numpy. Each vehicle may fly up to ``margin_s`` early or late along its predicted track.
When both are off by the same amount their distance is one the prediction reaches at
another time; what matters is the difference of the two errors, up to ``2 margin_s``. So a
pair (i, j) is in conflict when, for some time t and some shift ``|s| <= 2 margin_s``,
``|p_i(t + s) - p_j(t)| < separation_m``: exact up to the sampling. It is evaluated in two
stages: a bound first (``|p_i(t) - p_j(t)| - reach_i(t)``, with ``reach_i(t)`` the farthest
vehicle i gets from ``p_i(t)`` within the shift window), then the exact shifted minimum only
where the bound fails (near encounters).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcs.planning.deconflict.predict import Trajectory

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

SAMPLE_DT_S = 0.1
"""Spacing of the common time grid, s."""
TOL_M = 1e-3
"""A distance this little under the separation still counts as kept (float rounding of two
pads placed exactly ``separation_m`` apart), m."""


@dataclass(frozen=True)
class Samples:
    """Trajectories on a common grid ``t_k = k * dt_s``."""

    agents: tuple[str, ...]
    dt_s: float
    points_m: FloatArray
    """(n, T, 3) positions, world metres."""
    moving: NDArray[np.bool_] | None = None
    """(n, T): the vehicle moves then (between leaving its start and coming to rest); None:
    not known (every pair is held to the plain separation)."""
    resting: NDArray[np.bool_] | None = None
    """(n, T): the vehicle rests at its final point then (landed, or hovering at its goal)."""


@dataclass(frozen=True)
class Conflict:
    """The closest approach of one pair of vehicles in conflict."""

    a: str
    b: str
    time_s: float
    """Time of the closest approach, s from the common start."""
    distance_m: float
    """Predicted distance between the centres then (no timing error), m."""
    point_m: tuple[float, float, float]
    """Midpoint of the two centres then, world metres."""


def window_samples(margin_s: float, dt_s: float) -> int:
    """Samples of the relative shift window (2 margin_s) on each side."""
    return int(np.ceil(2.0 * margin_s / dt_s - 1e-9))


def reach_m(points_m: FloatArray, w: int) -> FloatArray:
    """(..., T): the farthest a track gets from p(t) within t +- w samples, m."""
    out = np.zeros(points_m.shape[:-1])
    n = points_m.shape[-2]
    for s in range(1, min(w, n - 1) + 1):
        step = np.linalg.norm(points_m[..., s:, :] - points_m[..., :-s, :], axis=-1)
        out[..., s:] = np.maximum(out[..., s:], step)
        out[..., :-s] = np.maximum(out[..., :-s], step)
    return out


def shifted_min_m(track_m: FloatArray, others_m: FloatArray, t_idx: IntArray, w: int) -> FloatArray:
    """min over |s| <= w of |track(t + s) - other(t)| at the given (other, t) entries."""
    n = track_m.shape[0]
    shifts = np.arange(-w, w + 1)
    idx = np.clip(t_idx[:, None] + shifts[None, :], 0, n - 1)
    d = np.linalg.norm(track_m[idx] - others_m[:, None, :], axis=-1)
    result: FloatArray = d.min(axis=1)
    return result


def too_close(
    track_m: FloatArray, reach: FloatArray, others_m: FloatArray, separation_m: float, w: int
) -> NDArray[np.bool_]:
    """(m,): which of the other tracks (m, T, 3) one track (T, 3) comes too close to."""
    d = np.linalg.norm(others_m - track_m[None], axis=-1)
    maybe = d - reach[None] < separation_m - TOL_M
    rows, cols = np.nonzero(maybe)
    bad = np.zeros(others_m.shape[0], dtype=bool)
    if rows.size == 0:
        return bad
    exact = shifted_min_m(track_m, others_m[rows, cols], cols.astype(np.int64), w)
    bad[rows[exact < separation_m - TOL_M]] = True
    return bad


def sample(trajectories: Sequence[Trajectory], horizon_s: float, dt_s: float) -> Samples:
    """Every trajectory on the grid 0, dt, ..., >= horizon_s."""
    steps = int(np.ceil(horizon_s / dt_s)) + 1
    times = dt_s * np.arange(steps, dtype=np.float64)
    points = (
        np.stack([tr.at(times) for tr in trajectories]) if trajectories else np.zeros((0, steps, 3))
    )
    return Samples(tuple(t.agent for t in trajectories), dt_s, points)


FAR_M = 1e6
"""Where a vehicle is put when a check does not apply to it then (each at its own point)."""


CHUNK_SAMPLES = 20
"""Samples per time chunk of the pair prefilter (:func:`near_pairs`)."""
PREFILTER_ENTRIES = 1 << 20
"""Pairs the prefilter compares at once (its working memory: 24 bytes each, three times)."""


def moving_rows(points_m: FloatArray) -> IntArray:
    """Indices of the tracks that move at all (a parked vehicle's track is one point)."""
    if points_m.shape[1] == 0:
        return np.zeros(0, dtype=np.int64)
    spread = (points_m.max(axis=1) - points_m.min(axis=1)).max(axis=1)
    rows: IntArray = np.flatnonzero(spread > 0.0).astype(np.int64)
    return rows


def near_pairs(points_m: FloatArray, limit_m: float, w: int) -> NDArray[np.bool_]:
    """(n, n) upper triangle: the pairs (i < j) that may come closer than ``limit_m``, each
    within the shift window of ``w`` samples. Per chunk of :data:`CHUNK_SAMPLES` samples,
    each track's box over the chunk widened by ``w`` samples on both sides; two boxes
    farther apart than ``limit_m`` clear the pair for that chunk. Two parked tracks (one
    point each) are a pair only if their points are that close. Conservative: a pair left
    out cannot conflict, so the exact checks run only on the pairs kept."""
    n, steps = points_m.shape[0], points_m.shape[1]
    near = np.zeros((n, n), dtype=bool)
    if n < 2 or steps == 0:
        return near
    mov = moving_rows(points_m)
    still = np.setdiff1d(np.arange(n), mov)
    if len(still) > 1:  # parked pairs: distance of their single points
        _mark_close(near, still, points_m[still, 0], limit_m)
    rows = max(1, PREFILTER_ENTRIES // n)  # pairs per block: bounded memory
    box_lo, box_hi = points_m[:, 0].copy(), points_m[:, 0].copy()  # a parked one's point
    for start in range(0, steps, CHUNK_SAMPLES):
        lo_k, hi_k = max(0, start - w), min(steps, start + CHUNK_SAMPLES + w)
        box_lo[mov] = points_m[mov, lo_k:hi_k].min(axis=1)
        box_hi[mov] = points_m[mov, lo_k:hi_k].max(axis=1)
        for b in range(0, len(mov), rows):
            block = mov[b : b + rows]
            lo_i, hi_i = box_lo[block, None, :], box_hi[block, None, :]
            gap = np.maximum(np.maximum(box_lo[None, :, :] - hi_i, lo_i - box_hi[None, :, :]), 0.0)
            near[block] |= np.einsum("ijk,ijk->ij", gap, gap) < limit_m * limit_m
    near |= near.T
    return np.triu(near, k=1)


def _mark_close(
    near: NDArray[np.bool_], idx: IntArray, points_m: FloatArray, limit_m: float
) -> None:
    """near[idx[i], idx[j]] for every two of the points (k, 3) closer than limit_m (the
    diagonal too: callers keep the upper triangle); in blocks of bounded memory."""
    step = max(1, PREFILTER_ENTRIES // max(1, len(idx)))
    for b in range(0, len(idx), step):
        d = points_m[b : b + step, None, :] - points_m[None, :, :]
        r, c = np.nonzero(np.einsum("ijk,ijk->ij", d, d) < limit_m * limit_m)
        near[idx[b + r], idx[c]] = True


def reach_moving_m(points_m: FloatArray, w: int) -> FloatArray:
    """:func:`reach_m` of every track, computed for the moving ones only (0 when parked)."""
    out = np.zeros(points_m.shape[:-1])
    mov = moving_rows(points_m)
    if len(mov):
        out[mov] = reach_m(points_m[mov], w)
    return out


def _close_pairs(
    points_m: FloatArray, separation_m: float, w: int, near: NDArray[np.bool_]
) -> list[tuple[int, int]]:
    """Every pair (i < j) of tracks closer than the separation within the shift window
    (``near``: the pairs that may be, from :func:`near_pairs`)."""
    reach = reach_moving_m(points_m, w)
    out: list[tuple[int, int]] = []
    for i in range(points_m.shape[0] - 1):
        js = np.flatnonzero(near[i])
        if js.size == 0:
            continue
        bad = too_close(points_m[i], reach[i], points_m[js], separation_m, w)
        out += [(i, int(js[k])) for k in np.flatnonzero(bad)]
    return out


def _rest_pairs(
    points_m: FloatArray,
    moving: NDArray[np.bool_],
    resting: NDArray[np.bool_],
    limit_m: float,
    w: int,
    near: NDArray[np.bool_],
) -> list[tuple[int, int]]:
    """Every pair (i < j) where one, moving (shifted within the window), comes closer than
    ``limit_m`` to the other resting at its final point. The bound of :func:`too_close` on
    the whole tracks picks the (pair, time) entries worth the exact check."""
    reach = reach_moving_m(points_m, w)
    far = np.zeros_like(points_m)
    far[:, :, 0] = FAR_M * np.arange(1, points_m.shape[0] + 1)[:, None]
    only_moving = np.where(moving[:, :, None], points_m, far)
    lim = limit_m - TOL_M
    out: list[tuple[int, int]] = []
    for i in range(points_m.shape[0] - 1):
        js = np.flatnonzero(near[i])
        if js.size == 0:
            continue
        others = points_m[js]
        d = np.linalg.norm(others - points_m[i][None], axis=-1)
        bad = np.zeros(others.shape[0], dtype=bool)
        rows, cols = np.nonzero((d - reach[i][None] < lim) & resting[js])  # i moves
        if rows.size:
            exact = shifted_min_m(only_moving[i], others[rows, cols], cols.astype(np.int64), w)
            bad[rows[exact < lim]] = True
        rows, cols = np.nonzero((d - reach[js] < lim) & resting[i][None])  # j moves
        for r in np.unique(rows):
            if bad[r]:
                continue
            t_idx = cols[rows == r].astype(np.int64)
            exact = shifted_min_m(only_moving[js[r]], points_m[i][t_idx], t_idx, w)
            bad[r] = bool((exact < lim).any())
        out += [(i, int(js[k])) for k in np.flatnonzero(bad)]
    return out


def find_conflicts(
    s: Samples, separation_m: float, margin_s: float = 0.0, rest_margin_m: float = 0.0
) -> list[Conflict]:
    """Every pair whose predicted bodies come closer than the separation (with the timing
    margin), and, with ``rest_margin_m`` and known ``moving`` / ``resting`` samples, every
    pair closer than ``separation_m + rest_margin_m`` while one moves and the other rests at
    its final point (a landing or a hover ends off its point; a pad or a parked vehicle is
    where it was measured)."""
    w = window_samples(margin_s, s.dt_s)
    resting = rest_margin_m > 0 and s.moving is not None and s.points_m.shape[0] > 1
    near = near_pairs(s.points_m, separation_m + (rest_margin_m if resting else 0.0), w)
    pairs = _close_pairs(s.points_m, separation_m, w, near)
    both: dict[tuple[int, int], NDArray[np.bool_]] = {}
    if resting and s.moving is not None:
        moving = s.moving
        placed = s.resting if s.resting is not None else np.zeros_like(moving)
        seen = set(pairs)
        limit_m = separation_m + rest_margin_m
        for i, j in _rest_pairs(s.points_m, moving, placed, limit_m, w, near):
            if (i, j) not in seen:
                pairs.append((i, j))
                both[(i, j)] = (moving[i] & placed[j]) | (placed[i] & moving[j])
    out: list[Conflict] = []
    for i, j in sorted(pairs):
        d = np.linalg.norm(s.points_m[i] - s.points_m[j], axis=-1)
        if (i, j) in both and both[(i, j)].any():
            d = np.where(both[(i, j)], d, np.inf)
        t = int(np.argmin(d))
        mid = 0.5 * (s.points_m[i, t] + s.points_m[j, t])
        out.append(
            Conflict(
                s.agents[i],
                s.agents[j],
                t * s.dt_s,
                float(d[t]),
                (float(mid[0]), float(mid[1]), float(mid[2])),
            )
        )
    return out


def min_separation_m(s: Samples, near_m: float = 5.0) -> float:
    """Smallest predicted distance between any two centres at any time (inf: < 2 vehicles).
    The pairs that may come within ``near_m`` (:func:`near_pairs`) are measured first; every
    pair only when none of them does (the others stay farther than ``near_m``)."""
    n = len(s.agents)
    if n < 2:
        return float("inf")
    best = _min_distance_m(s.points_m, near_pairs(s.points_m, near_m, 0))
    if best >= near_m:
        best = _min_distance_m(s.points_m, np.triu(np.ones((n, n), dtype=bool), k=1))
    return best


def _min_distance_m(points_m: FloatArray, pairs: NDArray[np.bool_]) -> float:
    best = float("inf")
    for i in range(points_m.shape[0] - 1):
        js = np.flatnonzero(pairs[i])
        if js.size:
            d = np.linalg.norm(points_m[js] - points_m[i][None], axis=-1)
            best = min(best, float(d.min()))
    return best
