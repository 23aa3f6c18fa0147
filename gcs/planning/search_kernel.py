"""Numba kernels of the voxel-grid search (see :mod:`gcs.planning.search` for the public API).

An indexed binary heap keyed by (f, g) with ties broken towards larger g, and one search
routine over the implicit 26-connected grid: multi-target, with an optional A* heuristic
``min over unsettled targets t of 2 x octile distance + escape excess of t`` (re-keyed when
a target settles; see :mod:`gcs.planning.search` for the escape balls and the proof).
Per voxel it uses g (float64), a stamp (int16) and a heap slot (int32): the stamp tells which
entries belong to the current search, so the arrays are never cleared between searches.
No parent links are stored: a path is recovered by descending g from the target (the
predecessor of a voxel is the neighbour n minimising g[n] + edge(n, voxel)).
"""

from __future__ import annotations

import math

import numba
import numpy as np

SQRT2 = math.sqrt(2.0)
SQRT3 = math.sqrt(3.0)
_CLOSED = -2


@numba.njit(cache=True, nogil=True)
def _less(fa: float, ga: float, fb: float, gb: float) -> bool:
    tol = 1e-12 * (abs(fa) + 1.0)
    if fa < fb - tol:
        return True
    if fa > fb + tol:
        return False
    return ga > gb


@numba.njit(cache=True, nogil=True)
def _sift_up(hf, hg, hn, pos, i):  # type: ignore[no-untyped-def]
    f, g, n = hf[i], hg[i], hn[i]
    while i > 0:
        p = (i - 1) >> 1
        if not _less(f, g, hf[p], hg[p]):
            break
        hf[i], hg[i], hn[i] = hf[p], hg[p], hn[p]
        pos[hn[i]] = i
        i = p
    hf[i], hg[i], hn[i] = f, g, n
    pos[n] = i


@numba.njit(cache=True, nogil=True)
def _sift_down(hf, hg, hn, pos, i, size):  # type: ignore[no-untyped-def]
    f, g, n = hf[i], hg[i], hn[i]
    while True:
        c = 2 * i + 1
        if c >= size:
            break
        if c + 1 < size and _less(hf[c + 1], hg[c + 1], hf[c], hg[c]):
            c += 1
        if not _less(hf[c], hg[c], f, g):
            break
        hf[i], hg[i], hn[i] = hf[c], hg[c], hn[c]
        pos[hn[i]] = i
        i = c
    hf[i], hg[i], hn[i] = f, g, n
    pos[n] = i


@numba.njit(cache=True, nogil=True)
def octile2(i, j, k, ti, tj, tk):  # type: ignore[no-untyped-def]
    a, b, c = abs(i - ti), abs(j - tj), abs(k - tk)
    if a < b:
        a, b = b, a
    if b < c:
        b, c = c, b
    if a < b:
        a, b = b, a
    return 2.0 * (SQRT3 * c + SQRT2 * (b - c) + (a - b))


@numba.njit(cache=True, nogil=True)
def _offsets():  # type: ignore[no-untyped-def]
    off = np.zeros((26, 3), dtype=np.int64)
    length = np.zeros(26, dtype=np.float64)
    n = 0
    for a in range(-1, 2):
        for b in range(-1, 2):
            for c in range(-1, 2):
                if a == 0 and b == 0 and c == 0:
                    continue
                off[n, 0], off[n, 1], off[n, 2] = a, b, c
                length[n] = math.sqrt(a * a + b * b + c * c)
                n += 1
    return off, length


@numba.njit(cache=True, nogil=True)
def _h(a, b, c, v, tc, alive, balls):  # type: ignore[no-untyped-def]
    """min over the unsettled targets t of 2 x octile(v, t) + excess_t(v) (consistent)."""
    bstart, bid, bx, bm, box = balls
    best = np.inf
    for t in range(len(alive)):
        if not alive[t]:
            continue
        d = octile2(a, b, c, tc[t, 0], tc[t, 1], tc[t, 2])
        x = bm[t]
        if x > 0.0:
            inside = box[t, 0] <= a <= box[t, 1] and box[t, 2] <= b <= box[t, 3]
            if inside and box[t, 4] <= c <= box[t, 5]:
                q = find_sorted(bid[bstart[t] : bstart[t + 1]], v)
                if q >= 0:
                    x = bx[bstart[t] + q]
        d += x
        if d < best:
            best = d
    return best


@numba.njit(cache=True, nogil=True)
def _escape(cost, shape, t, cap, g, stamp, pos, gen, hf, hg, hn):  # type: ignore[no-untyped-def]
    """Dijkstra from t in the excess metric ``edge(u, w) - 2 |uw|`` (>= 0) up to free space.

    Stops when it settles a voxel of cell value 1 (or after cap voxels): the settled voxels
    get their exact least excess X_t(v) of a path to t, every other voxel has X_t >= M, the
    last settled value. Returns (sorted ids, their X, M, bounding box, hf, hg, hn).
    """
    nx, ny, nz = shape[0], shape[1], shape[2]
    nyz = ny * nz
    off, length = _offsets()
    ids = np.empty(cap, np.int64)
    xs = np.empty(cap, np.float64)
    stamp[t], g[t] = gen, 0.0
    hf[0], hg[0], hn[0] = 0.0, 0.0, t
    pos[t] = 0
    size, count, m = 1, 0, 0.0
    while size > 0 and count < cap:
        v = hn[0]
        size -= 1
        if size > 0:
            hf[0], hg[0], hn[0] = hf[size], hg[size], hn[size]
            pos[hn[0]] = 0
            _sift_down(hf, hg, hn, pos, 0, size)
        pos[v] = _CLOSED
        ids[count], xs[count], m = v, g[v], g[v]
        count += 1
        cv = cost[v]
        if cv == 1.0:
            break
        i, j, k = v // nyz, (v // nz) % ny, v % nz
        for n in range(26):
            a, b, c = i + off[n, 0], j + off[n, 1], k + off[n, 2]
            if a < 0 or a >= nx or b < 0 or b >= ny or c < 0 or c >= nz:
                continue
            w = a * nyz + b * nz + c
            cw = cost[w]
            if not cw < np.inf:
                continue
            fresh = stamp[w] != gen
            if not fresh and pos[w] == _CLOSED:
                continue
            xw = g[v] + (0.5 * (cv + cw) - 1.0) * length[n]
            if fresh or xw < g[w]:
                if fresh:
                    stamp[w] = gen
                    if size == len(hn):
                        hf, hg, hn = _grow(hf, hg, hn)
                    slot = size
                    size += 1
                else:
                    slot = pos[w]
                g[w] = xw
                hf[slot], hg[slot], hn[slot] = xw, xw, w
                _sift_up(hf, hg, hn, pos, slot)
    order = np.argsort(ids[:count])
    box = np.empty(6, np.int64)
    box[0::2] = nx, ny, nz
    box[1::2] = -1
    for q in range(count):
        v = ids[q]
        for ax, coord in enumerate((v // nyz, (v // nz) % ny, v % nz)):
            box[2 * ax] = min(box[2 * ax], coord)
            box[2 * ax + 1] = max(box[2 * ax + 1], coord)
    return ids[:count][order].copy(), xs[:count][order].copy(), m, box, hf, hg, hn


@numba.njit(cache=True, nogil=True)
def _balls(cost, shape, targets, cap, g, stamp, pos, gen0, hf, hg, hn):  # type: ignore[no-untyped-def]
    """Escape balls of the targets (generations gen0, gen0 + 1, ...), packed for :func:`_h`."""
    nt = len(targets)
    bstart = np.zeros(nt + 1, np.int64)
    bid = np.empty(nt * cap, np.int64)
    bx = np.empty(nt * cap, np.float64)
    bm = np.empty(nt, np.float64)
    box = np.empty((nt, 6), np.int64)
    for t in range(nt):
        ids, xs, m, bb, hf, hg, hn = _escape(
            cost, shape, targets[t], cap, g, stamp, pos, gen0 + t, hf, hg, hn
        )
        n0 = bstart[t]
        bid[n0 : n0 + len(ids)] = ids
        bx[n0 : n0 + len(ids)] = xs
        bstart[t + 1] = n0 + len(ids)
        bm[t] = m
        box[t] = bb
    n = bstart[nt]
    return (bstart, bid[:n].copy(), bx[:n].copy(), bm, box), hf, hg, hn


@numba.njit(cache=True, nogil=True)
def _rekey(hf, hg, hn, pos, size, tc, alive, balls, nyz, ny, nz):  # type: ignore[no-untyped-def]
    """New heuristic after a target was settled: recompute every key and re-heapify."""
    for s in range(size):
        v = hn[s]
        hf[s] = hg[s] + _h(v // nyz, (v // nz) % ny, v % nz, v, tc, alive, balls)
    for s in range(size // 2 - 1, -1, -1):
        _sift_down(hf, hg, hn, pos, s, size)


@numba.njit(cache=True, nogil=True)
def find_sorted(sorted_ids, v):  # type: ignore[no-untyped-def]
    """Index of v in a sorted array, or -1."""
    lo, hi = 0, len(sorted_ids)
    while lo < hi:
        mid = (lo + hi) >> 1
        if sorted_ids[mid] < v:
            lo = mid + 1
        else:
            hi = mid
    return lo if lo < len(sorted_ids) and sorted_ids[lo] == v else -1


@numba.njit(cache=True, nogil=True)
def _search(cost, shape, src, targets, use_h, balls, g, stamp, pos, gen, hf, hg, hn):  # type: ignore[no-untyped-def]
    """One search from src until every (sorted, distinct) target is settled.

    use_h: A* with the heuristic min over unsettled targets of 2 x octile plus the
    target's escape excess from ``balls`` (re-keyed each time a target is settled);
    otherwise Dijkstra. Returns (hf, hg, hn, expanded, size): the heap arrays (grown
    if needed), the number of voxels expanded and the number left open (heap 0 .. size-1).
    """
    nx, ny, nz = shape[0], shape[1], shape[2]
    nyz = ny * nz
    off, length = _offsets()
    tc = np.empty((len(targets), 3), np.int64)
    for t in range(len(targets)):
        tc[t, 0], tc[t, 1], tc[t, 2] = targets[t] // nyz, (targets[t] // nz) % ny, targets[t] % nz
    alive = np.ones(len(targets), np.bool_)
    stamp[src], g[src] = gen, 0.0
    hf[0], hg[0], hn[0] = 0.0, 0.0, src
    pos[src] = 0
    size, remaining, expanded = 1, len(targets), 0
    while size > 0 and remaining > 0:
        v = hn[0]
        size -= 1
        if size > 0:
            hf[0], hg[0], hn[0] = hf[size], hg[size], hn[size]
            pos[hn[0]] = 0
            _sift_down(hf, hg, hn, pos, 0, size)
        pos[v] = _CLOSED
        expanded += 1
        t = find_sorted(targets, v)
        if t >= 0:
            remaining -= 1
            alive[t] = False
            if use_h and remaining > 0:
                _rekey(hf, hg, hn, pos, size, tc, alive, balls, nyz, ny, nz)
        gv, cv = g[v], cost[v]
        i, j, k = v // nyz, (v // nz) % ny, v % nz
        for n in range(26):
            a, b, c = i + off[n, 0], j + off[n, 1], k + off[n, 2]
            if a < 0 or a >= nx or b < 0 or b >= ny or c < 0 or c >= nz:
                continue
            w = a * nyz + b * nz + c
            cw = cost[w]
            if not cw < np.inf:
                continue
            fresh = stamp[w] != gen
            if not fresh and pos[w] == _CLOSED:
                continue
            gw = gv + (1.0 + 0.5 * (cv + cw)) * length[n]
            if fresh or gw < g[w]:
                h = _h(a, b, c, w, tc, alive, balls) if use_h else 0.0
                if fresh:
                    stamp[w] = gen
                    if size == len(hn):
                        hf, hg, hn = _grow(hf, hg, hn)
                    slot = size
                    size += 1
                else:
                    slot = pos[w]
                g[w] = gw
                hf[slot], hg[slot], hn[slot] = gw + h, gw, w
                _sift_up(hf, hg, hn, pos, slot)
    return hf, hg, hn, expanded, size


@numba.njit(cache=True, nogil=True)
def _grow(hf, hg, hn):  # type: ignore[no-untyped-def]
    m = 2 * len(hn)
    nf, ng, nn = np.empty(m, np.float64), np.empty(m, np.float64), np.empty(m, np.int32)
    nf[: len(hf)], ng[: len(hg)], nn[: len(hn)] = hf, hg, hn
    return nf, ng, nn


@numba.njit(cache=True, nogil=True)
def _settled(g, stamp, pos, gen, voxels):  # type: ignore[no-untyped-def]
    """Costs of the given voxels in the last search (inf where not settled)."""
    out = np.empty(len(voxels), np.float64)
    for q in range(len(voxels)):
        v = voxels[q]
        out[q] = g[v] if stamp[v] == gen and pos[v] == _CLOSED else np.inf
    return out


@numba.njit(cache=True, nogil=True)
def _trace(cost, shape, g, stamp, pos, gen, src, target):  # type: ignore[no-untyped-def]
    """Voxel ids from src to a settled target of the last search, by descent along g.

    Each step goes to the settled neighbour n minimising g[n] + edge(n, v) (the first in
    the fixed neighbour order on ties), computed with the same floating-point expression as
    the search, so the predecessor that set g[v] (settled: only settled voxels relax) is
    always a candidate and g strictly decreases down to the source (g = 0). Settled g are
    exact distances whatever the search, so A* and multi-target searches mostly trace the
    same path.
    """
    ny, nz = shape[1], shape[2]
    nyz = ny * nz
    off, length = _offsets()
    out = np.empty(64, np.int64)
    out[0] = target
    n, v = 1, target
    while v != src:
        i, j, k = v // nyz, (v // nz) % ny, v % nz
        best, step = np.inf, -1
        for q in range(26):
            a, b, c = i + off[q, 0], j + off[q, 1], k + off[q, 2]
            if a < 0 or a >= shape[0] or b < 0 or b >= ny or c < 0 or c >= nz:
                continue
            w = a * nyz + b * nz + c
            if stamp[w] != gen or pos[w] != _CLOSED or not cost[w] < np.inf:
                continue
            val = g[w] + (1.0 + 0.5 * (cost[w] + cost[v])) * length[q]
            if val < best:
                best, step = val, w
        if step < 0 or not g[step] < g[v]:
            return out[:0].copy()  # cannot happen for a settled target; never loop
        if n == len(out):
            bigger = np.empty(2 * n, np.int64)
            bigger[:n] = out
            out = bigger
        out[n] = step
        n += 1
        v = step
    return out[:n][::-1].copy()
