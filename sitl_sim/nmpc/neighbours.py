"""Neighbours of the avoiding NMPC: received predictions aligned in time, picked, biased.

A vehicle broadcasts its predicted positions (its x0 and the N predicted stages, Ts apart).
A receiver needs them at its own stage times, so a broadcast is interpolated on its stage
times and, past its end (a late or missed broadcast), extrapolated with its last predicted
velocity. A neighbour silent for longer than :data:`STALE_S` is kept where it was last known
and its distance grows with the silence (:data:`GROWTH_MPS`, at most :data:`MAX_GROWTH_M`):
it may have moved anywhere near there.

The right-of-way rule (who yields): every vehicle passes every other on its right. Each
neighbour's positions are shifted by ``keep_right_m`` to the left of this vehicle's wanted
direction of travel (its reference velocity: constant along a leg, so the shift does not jump
from one period to the next), and its distance grows by the same amount, so the separation
still holds for the real positions while passing on the left costs more. Two vehicles head-on then
both turn right and a ring of vehicles swapping places turns into a roundabout: a symmetric
meeting has no saddle point to stall in. Only the M nearest neighbours (by predicted gap over
the horizon, within ``radius_m``) get a slot.
"""

from __future__ import annotations

import numpy as np

from sitl_sim.dynamics.plant import NX, kernels, param_vector
from sitl_sim.dynamics.radio import Broadcast
from sitl_sim.nmpc.model import FloatArray, NmpcConfig

STALE_S = 0.5
"""A neighbour whose newest broadcast is older than this counts as silent, s."""
GROWTH_MPS = 0.3
"""Growth of a silent neighbour's distance per second of silence, m/s."""
MAX_GROWTH_M = 2.0
"""Largest growth of a silent neighbour's distance, m."""
KEEP_RIGHT_M = 0.2
"""Default sideways shift of the right-of-way rule, m."""
__all__ = ["Broadcast", "aligned", "aligned_many", "broadcast_positions", "pick"]

MIN_HEADING = 0.1
"""A wanted velocity below this has no direction: no shift (hover, holds), m/s."""


def broadcast_positions(x: FloatArray, u_seqs: FloatArray, config: NmpcConfig) -> FloatArray:
    """What n vehicles broadcast: their positions now and the N positions the model (5)
    predicts under their input sequences (n, N, 3): (n, N + 1, 3) (compiled RK4 rollout)."""
    xs = np.array(np.reshape(x, (-1, NX)), dtype=np.float64, order="C")
    u = np.array(np.reshape(u_seqs, (len(xs), -1, 3)), dtype=np.float64, order="C")
    h = config.ts_s / config.rk4_substeps
    out: FloatArray = kernels().rollout_positions(
        xs, u, param_vector(config.plant), float(h), int(config.rk4_substeps)
    )
    return out


def aligned(b: Broadcast, t_s: float, n: int, ts_s: float) -> tuple[FloatArray, float]:
    """The sender's positions at t_s + (k + 1) ts_s, k < n (n, 3), and how much its
    distance grows (m): interpolated, extrapolated past the end, or held once stale."""
    age_s = t_s - b.stamp_s
    rows = np.asarray(b.positions_m, dtype=np.float64)
    if age_s > STALE_S:
        grow = min(MAX_GROWTH_M, GROWTH_MPS * (age_s - STALE_S))
        return np.repeat(rows[:1], n, axis=0), grow
    times = t_s + ts_s * np.arange(1, n + 1, dtype=np.float64)
    stage_t = b.stamp_s + b.ts_s * np.arange(len(rows), dtype=np.float64)
    out = np.empty((n, 3))
    for axis in range(3):
        out[:, axis] = np.interp(times, stage_t, rows[:, axis])
    past = times > stage_t[-1]
    if past.any() and len(rows) >= 2:
        velocity = (rows[-1] - rows[-2]) / b.ts_s
        out[past] = rows[-1] + np.outer(times[past] - stage_t[-1], velocity)
    return out, 0.0


def aligned_many(
    stamps_s: FloatArray, ts_each_s: FloatArray, rows_m: FloatArray, t_s: float, n: int, ts_s: float
) -> tuple[FloatArray, FloatArray]:
    """:func:`aligned` of h broadcasts of the same length at once: their stamps (h,), stage
    periods (h,) and positions (h, L, 3) -> positions (h, n, 3) and growths (h,). One numpy
    pass for every broadcast a worker heard (not one Python call per vehicle and neighbour);
    the same numbers as :func:`aligned` (interpolation as ``np.interp`` computes it)."""
    rows = np.asarray(rows_m, dtype=np.float64)
    stamps = np.asarray(stamps_s, dtype=np.float64).reshape(-1)
    period = np.asarray(ts_each_s, dtype=np.float64).reshape(-1)
    h, length = rows.shape[0], rows.shape[1]
    out = np.empty((h, n, 3))
    grow = np.zeros(h)
    if h == 0:
        return out, grow
    times = t_s + ts_s * np.arange(1, n + 1, dtype=np.float64)
    if length == 1:
        out[:] = rows[:, :1]
    else:
        stage_t = stamps[:, None] + period[:, None] * np.arange(length, dtype=np.float64)
        # segment j of each time: stage_t[j] <= time < stage_t[j + 1] (clamped to the ends)
        j = (stage_t[:, None, :] <= times[None, :, None]).sum(axis=2) - 1
        j = np.clip(j, 0, length - 2)
        at = np.arange(h)[:, None]
        x0, x1 = stage_t[at, j], stage_t[at, j + 1]
        y0, y1 = rows[at, j], rows[at, j + 1]
        slope = (y1 - y0) / (x1 - x0)[..., None]
        out[:] = slope * (times[None, :] - x0)[..., None] + y0
        before = times[None, :] < stage_t[:, :1]
        out[before] = np.broadcast_to(rows[:, :1], out.shape)[before]
        last_t = stage_t[:, -1]
        past = times[None, :] > last_t[:, None]
        if past.any():
            velocity = (rows[:, -1] - rows[:, -2]) / period[:, None]
            tail = (
                rows[:, -1][:, None, :]
                + (times[None, :] - last_t[:, None])[..., None] * velocity[:, None, :]
            )
            out[past] = tail[past]
    age = t_s - stamps
    stale = age > STALE_S
    if stale.any():
        out[stale] = rows[stale, :1]
        grow[stale] = np.minimum(MAX_GROWTH_M, GROWTH_MPS * (age[stale] - STALE_S))
    return out, grow


def pick(
    own_m: FloatArray,
    others_m: FloatArray,
    separation_m: FloatArray,
    slots: int,
    radius_m: float,
    heading_xy: FloatArray | None = None,
    keep_right_m: float = KEEP_RIGHT_M,
) -> tuple[FloatArray, FloatArray]:
    """Slots (k <= slots, N, 3) and their distances (k,) for the avoiding solver.

    ``own_m`` (N, 3): this vehicle's predicted positions (or its position repeated);
    ``others_m`` (n, N, 3) with distances ``separation_m`` (n,): the aligned neighbours;
    ``heading_xy``: the wanted horizontal direction of travel (None or ~0: no shift)."""
    others = np.asarray(others_m, dtype=np.float64).reshape(-1, *np.shape(own_m))
    if len(others) == 0:
        return np.empty((0, *np.shape(own_m))), np.empty(0)
    d = np.asarray(separation_m, dtype=np.float64)
    gaps = np.linalg.norm(others - own_m[None], axis=2).min(axis=1) - d
    near = np.flatnonzero(gaps <= radius_m)
    chosen = near[np.argsort(gaps[near], kind="stable")][:slots]
    picked = others[chosen].copy()
    if heading_xy is None:
        return picked, d[chosen]
    length = float(np.hypot(heading_xy[0], heading_xy[1]))
    if length < MIN_HEADING:
        return picked, d[chosen]
    left = np.array([-heading_xy[1] / length, heading_xy[0] / length, 0.0])
    picked += keep_right_m * left
    return picked, d[chosen] + keep_right_m
