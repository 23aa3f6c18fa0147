"""Numba kernels of the Euclidean distance transform (see :mod:`gcs.planning.clearance`).

Called through :mod:`gcs.planning.kernels` (ahead-of-time built, or these JIT functions).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def _envelope(f, d, v, z):  # type: ignore[no-untyped-def]
    """d[q] = min_p (q - p)^2 + f[p] over the finite f[p]; inf when none is finite."""
    n = len(f)
    k = -1
    for q in range(n):
        if not f[q] < np.inf:
            continue
        s = -np.inf
        while k >= 0:
            p = v[k]
            s = ((f[q] + q * q) - (f[p] + p * p)) / (2.0 * q - 2.0 * p)
            if s <= z[k]:
                k -= 1
            else:
                break
        k += 1
        v[k] = q
        z[k] = -np.inf if k == 0 else s
        z[k + 1] = np.inf
    if k < 0:
        d[:] = np.inf
        return
    j = 0
    for q in range(n):
        while z[j + 1] < q:
            j += 1
        d[q] = (q - v[j]) ** 2 + f[v[j]]


@numba.njit(cache=True, nogil=True)
def _edt(occupied, resolution):  # type: ignore[no-untyped-def]
    nx, ny, nz = occupied.shape
    out = np.empty((nx, ny, nz), dtype=np.float32)
    m = max(nx, ny, nz)
    f, d = np.empty(m), np.empty(m)
    v, z = np.empty(m, np.int64), np.empty(m + 1)
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                f[k] = 0.0 if occupied[i, j, k] else np.inf
            _envelope(f[:nz], d[:nz], v, z)
            for k in range(nz):
                out[i, j, k] = d[k]
    for i in range(nx):
        for k in range(nz):
            for j in range(ny):
                f[j] = out[i, j, k]
            _envelope(f[:ny], d[:ny], v, z)
            for j in range(ny):
                out[i, j, k] = d[j]
    for j in range(ny):
        for k in range(nz):
            for i in range(nx):
                f[i] = out[i, j, k]
            _envelope(f[:nx], d[:nx], v, z)
            for i in range(nx):
                out[i, j, k] = np.sqrt(d[i]) * resolution
    return out
