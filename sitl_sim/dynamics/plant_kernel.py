"""Compiled kernels of eq. (4) (numba): the plant's RK4 step and the broadcast's rollout.

Why compiled: the simulator integrates a handful of vehicles per worker, so numpy spends
its time on call overhead, not arithmetic. A plant period is about a hundred tiny numpy
operations, and the positions every vehicle broadcasts (its state rolled out over the NMPC
horizon, :func:`sitl_sim.nmpc.neighbours.broadcast_positions`) take dozens of periods per
control tick. These loops do the same arithmetic in the same order on each vehicle's row.

Parameters come as one float64 array ``params``: gravity, drag x, y, z, roll gain, roll tau,
pitch gain, pitch tau (:func:`sitl_sim.dynamics.plant.param_vector`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

NXK = 8
"""States per vehicle (the plant's NX, repeated here so this module imports nothing)."""


@numba.njit(cache=True, nogil=True)
def _deriv(x, u, wx, wy, wz, p, out):  # type: ignore[no-untyped-def]
    """Time derivative of one vehicle's state x (8,) under input u (3,) and wind (wx, wy, wz)."""
    roll = x[6]
    pitch = x[7]
    thrust = u[0]
    cos_roll = math.cos(roll)
    out[0] = x[3]
    out[1] = x[4]
    out[2] = x[5]
    out[3] = thrust * cos_roll * math.sin(pitch) - p[1] * (x[3] - wx)
    out[4] = -thrust * math.sin(roll) - p[2] * (x[4] - wy)
    out[5] = thrust * cos_roll * math.cos(pitch) - p[0] - p[3] * (x[5] - wz)
    out[6] = (p[4] * u[1] - roll) / p[5]
    out[7] = (p[6] * u[2] - pitch) / p[7]


@numba.njit(cache=True, nogil=True)
def _rk4_row(x, u, wx, wy, wz, p, dt_s, scratch, out):  # type: ignore[no-untyped-def]
    """One classic RK4 step of one vehicle from x into out (scratch: (5, 8), k1..k4, tmp)."""
    k1, k2, k3, k4, tmp = scratch[0], scratch[1], scratch[2], scratch[3], scratch[4]
    half = 0.5 * dt_s
    _deriv(x, u, wx, wy, wz, p, k1)
    for i in range(NXK):
        tmp[i] = x[i] + half * k1[i]
    _deriv(tmp, u, wx, wy, wz, p, k2)
    for i in range(NXK):
        tmp[i] = x[i] + half * k2[i]
    _deriv(tmp, u, wx, wy, wz, p, k3)
    for i in range(NXK):
        tmp[i] = x[i] + dt_s * k3[i]
    _deriv(tmp, u, wx, wy, wz, p, k4)
    sixth = dt_s / 6.0
    for i in range(NXK):
        out[i] = x[i] + sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@numba.njit(cache=True, nogil=True)
def rk4_rows(x, u, wind, p, dt_s):  # type: ignore[no-untyped-def]
    """RK4 step of n vehicles: states (n, 8), inputs (n, 3), winds (n, 3) -> (n, 8)."""
    n = x.shape[0]
    out = np.empty_like(x)
    scratch = np.empty((5, NXK))
    for r in range(n):
        _rk4_row(x[r], u[r], wind[r, 0], wind[r, 1], wind[r, 2], p, dt_s, scratch, out[r])
    return out


@numba.njit(cache=True, nogil=True)
def deriv_rows(x, u, wind, p):  # type: ignore[no-untyped-def]
    """Time derivatives of n vehicles (n, 8)."""
    out = np.empty_like(x)
    for r in range(x.shape[0]):
        _deriv(x[r], u[r], wind[r, 0], wind[r, 1], wind[r, 2], p, out[r])
    return out


@numba.njit(cache=True, nogil=True)
def plant_steps(x, u, ground, wind, p, dt_s, steps, tol_m):  # type: ignore[no-untyped-def]
    """``steps`` plant periods of n vehicles with ground contact (see Plant.step)."""
    n = x.shape[0]
    cur = x.copy()
    nxt = np.empty(NXK)
    scratch = np.empty((5, NXK))
    for r in range(n):
        row = cur[r]
        for _ in range(steps):
            landed = row[2] <= ground[r] + tol_m and u[r, 0] < p[0]
            _rk4_row(row, u[r], wind[r, 0], wind[r, 1], wind[r, 2], p, dt_s, scratch, nxt)
            if landed:
                for i in range(3):
                    nxt[i] = row[i]
                    nxt[3 + i] = 0.0
            if nxt[2] < ground[r]:
                nxt[2] = ground[r]
                nxt[5] = max(nxt[5], 0.0)
            for i in range(NXK):
                row[i] = nxt[i]
    return cur


@numba.njit(cache=True, nogil=True)
def rollout_positions(x, u_seqs, p, h_s, substeps):  # type: ignore[no-untyped-def]
    """Positions (n, N + 1, 3) of n vehicles from x (n, 8) under inputs (n, N, 3), each
    stage ``substeps`` RK4 steps of ``h_s`` in still air (the NMPC's model, no ground)."""
    n = x.shape[0]
    stages = u_seqs.shape[1]
    out = np.empty((n, stages + 1, 3))
    row = np.empty(NXK)
    nxt = np.empty(NXK)
    scratch = np.empty((5, NXK))
    for r in range(n):
        for i in range(NXK):
            row[i] = x[r, i]
        out[r, 0, 0] = row[0]
        out[r, 0, 1] = row[1]
        out[r, 0, 2] = row[2]
        for k in range(stages):
            for _ in range(substeps):
                _rk4_row(row, u_seqs[r, k], 0.0, 0.0, 0.0, p, h_s, scratch, nxt)
                for i in range(NXK):
                    row[i] = nxt[i]
            out[r, k + 1, 0] = row[0]
            out[r, k + 1, 1] = row[1]
            out[r, k + 1, 2] = row[2]
    return out
