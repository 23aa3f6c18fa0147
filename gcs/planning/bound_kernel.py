"""Numba kernel of the frontier bound: what a finished search proves about targets it missed.

Every path from the source to a voxel t the search did not settle leaves the closed set
through an open voxel w, and its prefix up to w costs at least g(w) (the best via closed
voxels). So ``d(src, t) >= min over open w of g(w) + lb(w, t)`` with any admissible lb;
here ``2 x octile(w, t) + tail[t]``, where ``tail[t]`` bounds the excess of the last step
into t. With nothing left open, an unsettled t is unreachable: the bound is inf.
"""

from __future__ import annotations

import numba
import numpy as np

from gcs.planning.search_kernel import octile2


@numba.njit(cache=True, nogil=True)
def _frontier_bounds(hg, hn, size, shape, watch, tail):  # type: ignore[no-untyped-def]
    """min over the open heap entries w of hg[w] + 2 x octile(w, t) + tail[t], per t."""
    ny, nz = shape[1], shape[2]
    nyz = ny * nz
    nt = len(watch)
    out = np.full(nt, np.inf)
    ti = np.empty((nt, 3), np.int64)
    for t in range(nt):
        v = watch[t]
        ti[t, 0], ti[t, 1], ti[t, 2] = v // nyz, (v // nz) % ny, v % nz
    for s in range(size):
        w = hn[s]
        a, b, c = w // nyz, (w // nz) % ny, w % nz
        gw = hg[s]
        for t in range(nt):
            d = octile2(a, b, c, ti[t, 0], ti[t, 1], ti[t, 2])
            val = gw + d + (tail[t] if d > 0.0 else 0.0)
            if val < out[t]:
                out[t] = val
    return out
