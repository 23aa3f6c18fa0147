"""Shortest D*+ paths on the implicit 26-connected voxel grid (numba kernels).

Two searches share one kernel: a multi-target Dijkstra from one source that stops once every
target is settled (a whole row of the cost matrix), and A* for one pair with the heuristic
``2 x octile distance`` (the exact step-length of an empty 26-connected grid times the
cheapest cell value pair, so admissible and consistent, and never below 2 x Euclidean).
Ties of f are broken towards larger g, which keeps A* from flooding plateaus.

The grid is never turned into a graph: a search needs per voxel 8 B (g) + 4 B (parent) +
4 B (generation stamp) + 4 B (heap slot), allocated once per batch and reused through the
stamp. Batches run on all cores through Python threads (the kernels release the GIL).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np
from numpy.typing import NDArray

SQRT2 = math.sqrt(2.0)
SQRT3 = math.sqrt(3.0)
_CLOSED = -2
MAX_HEURISTIC_TARGETS = 32
"""Multi-target searches use the min-over-targets A* heuristic up to this many targets."""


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
def _octile2(i, j, k, ti, tj, tk):  # type: ignore[no-untyped-def]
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
def _h(a, b, c, tc, alive):  # type: ignore[no-untyped-def]
    """min over the unsettled targets of 2 x octile distance (consistent)."""
    best = np.inf
    for t in range(len(alive)):
        if alive[t]:
            d = _octile2(a, b, c, tc[t, 0], tc[t, 1], tc[t, 2])
            if d < best:
                best = d
    return best


@numba.njit(cache=True, nogil=True)
def _rekey(hf, hg, hn, pos, size, tc, alive, nyz, ny, nz):  # type: ignore[no-untyped-def]
    """New heuristic after a target was settled: recompute every key and re-heapify."""
    for s in range(size):
        v = hn[s]
        hf[s] = hg[s] + _h(v // nyz, (v // nz) % ny, v % nz, tc, alive)
    for s in range(size // 2 - 1, -1, -1):
        _sift_down(hf, hg, hn, pos, s, size)


@numba.njit(cache=True, nogil=True)
def _find(sorted_ids, v):  # type: ignore[no-untyped-def]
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
def _search(cost, shape, src, targets, use_h, g, parent, stamp, pos, gen, hf, hg, hn):  # type: ignore[no-untyped-def]
    """One search from src until every (sorted, distinct) target is settled.

    use_h: A* with the heuristic min over unsettled targets of 2 x octile (re-keyed each
    time a target is settled); otherwise Dijkstra. Returns (hf, hg, hn, expanded): the
    heap arrays (grown if needed) and the number of voxels expanded.
    """
    nx, ny, nz = shape[0], shape[1], shape[2]
    nyz = ny * nz
    off, length = _offsets()
    tc = np.empty((len(targets), 3), np.int64)
    for t in range(len(targets)):
        tc[t, 0], tc[t, 1], tc[t, 2] = targets[t] // nyz, (targets[t] // nz) % ny, targets[t] % nz
    alive = np.ones(len(targets), np.bool_)
    stamp[src], g[src], parent[src] = gen, 0.0, -1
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
        t = _find(targets, v)
        if t >= 0:
            remaining -= 1
            alive[t] = False
            if use_h and remaining > 0:
                _rekey(hf, hg, hn, pos, size, tc, alive, nyz, ny, nz)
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
                h = _h(a, b, c, tc, alive) if use_h else 0.0
                if fresh:
                    stamp[w] = gen
                    if size == len(hn):
                        hf, hg, hn = _grow(hf, hg, hn)
                    slot = size
                    size += 1
                else:
                    slot = pos[w]
                g[w], parent[w] = gw, v
                hf[slot], hg[slot], hn[slot] = gw + h, gw, w
                _sift_up(hf, hg, hn, pos, slot)
    return hf, hg, hn, expanded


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
def _trace(parent, target):  # type: ignore[no-untyped-def]
    """Voxel ids from the source to target along the parent links."""
    n, v = 0, target
    while v >= 0:
        n += 1
        v = parent[v]
    path = np.empty(n, np.int64)
    v = target
    for q in range(n - 1, -1, -1):
        path[q] = v
        v = parent[v]
    return path


class Workspace:
    """Per-thread search arrays (20 bytes per voxel), reused across searches via the stamp."""

    def __init__(self, nvox: int) -> None:
        self.g = np.empty(nvox, np.float64)
        self.parent = np.empty(nvox, np.int32)
        self.stamp = np.zeros(nvox, np.int32)
        self.pos = np.empty(nvox, np.int32)
        self.heap = (
            np.empty(4096, np.float64),
            np.empty(4096, np.float64),
            np.empty(4096, np.int32),
        )
        self.gen = 0
        self.expanded = 0

    def run(
        self,
        cost: NDArray[np.float64],
        shape: NDArray[np.int64],
        src: int,
        targets: NDArray[np.int64],
        use_h: bool,
    ) -> NDArray[np.float64]:
        """One search; costs of the sorted distinct targets (inf where unreachable)."""
        self.gen += 1
        hf, hg, hn, expanded = _search(
            cost,
            shape,
            src,
            targets,
            use_h,
            self.g,
            self.parent,
            self.stamp,
            self.pos,
            self.gen,
            *self.heap,
        )
        self.heap = (hf, hg, hn)
        self.expanded += int(expanded)
        return _settled(self.g, self.stamp, self.pos, self.gen, targets)  # type: ignore[no-any-return]

    def path_to(self, target: int) -> NDArray[np.int64]:
        """Path of the last search to a settled target."""
        return _trace(self.parent, target)  # type: ignore[no-any-return]


def multi_target_kernel(
    cost: NDArray[np.float64],
    shape: NDArray[np.int64],
    sources: NDArray[np.int64],
    targets: NDArray[np.int64],
    use_h: bool,
) -> tuple[NDArray[np.float64], int]:
    """Costs (len(sources), len(targets)) of multi-target searches, one thread; expanded."""
    ws = Workspace(len(cost))
    distinct, inverse = np.unique(targets, return_inverse=True)
    out = np.empty((len(sources), len(targets)), np.float64)
    for s, src in enumerate(sources):
        out[s] = ws.run(cost, shape, int(src), distinct, use_h)[inverse]
    return out, ws.expanded


def astar_kernel(
    cost: NDArray[np.float64],
    shape: NDArray[np.int64],
    sources: NDArray[np.int64],
    targets: NDArray[np.int64],
) -> tuple[NDArray[np.float64], list[NDArray[np.int64]], int]:
    """A* for each (sources[p], targets[p]), one thread: costs, paths, expanded."""
    ws = Workspace(len(cost))
    costs = np.empty(len(sources), np.float64)
    paths: list[NDArray[np.int64]] = []
    one = np.empty(1, np.int64)
    for p, (src, dst) in enumerate(zip(sources, targets, strict=True)):
        one[0] = dst
        costs[p] = ws.run(cost, shape, int(src), one, True)[0]
        paths.append(ws.path_to(int(dst)) if costs[p] < np.inf else np.zeros(0, np.int64))
    return costs, paths, ws.expanded


SMALL_GRID_VOXELS = 100_000
"""Below this many voxels a batch runs on one thread (thread start-up costs more)."""


def default_threads(nvox: int) -> int:
    """Worker threads for search batches: the machine's cores, one for small grids."""
    return 1 if nvox < SMALL_GRID_VOXELS else max(1, os.cpu_count() or 1)


def _chunks(n: int, parts: int) -> list[NDArray[np.int64]]:
    """Interleaved index chunks (balances searches of different lengths)."""
    return [np.arange(p, n, parts, dtype=np.int64) for p in range(min(parts, n))]


def _run(work: Callable[[NDArray[np.int64]], int], chunks: list[NDArray[np.int64]]) -> int:
    """Run the chunks (on threads when there are several); total voxels expanded."""
    if len(chunks) <= 1:
        return sum(work(c) for c in chunks)
    with ThreadPoolExecutor(len(chunks)) as pool:
        return sum(pool.map(work, chunks))


def _prep(cost: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    flat = np.ascontiguousarray(cost, dtype=np.float64).reshape(-1)
    return flat, np.asarray(cost.shape, dtype=np.int64)


def multi_target_costs(
    cost: NDArray[np.float64],
    sources: NDArray[np.int64],
    targets: NDArray[np.int64],
    threads: int | None = None,
) -> tuple[NDArray[np.float64], int]:
    """Cost from every source voxel id to every target voxel id; (matrix, voxels expanded).

    With up to MAX_HEURISTIC_TARGETS distinct targets each search is an A* guided by the
    nearest unsettled target; with more, the heuristic costs more than it saves: Dijkstra.
    """
    flat, shape = _prep(cost)
    src = np.asarray(sources, dtype=np.int64)
    tgt = np.asarray(targets, dtype=np.int64)
    out = np.empty((len(src), len(tgt)), dtype=np.float64)
    use_h = len(np.unique(tgt)) <= MAX_HEURISTIC_TARGETS
    chunks = _chunks(len(src), threads or default_threads(len(flat)))

    def work(idx: NDArray[np.int64]) -> int:
        rows, expanded = multi_target_kernel(flat, shape, src[idx], tgt, use_h)
        out[idx] = rows
        return expanded

    return out, _run(work, chunks)


def astar_pairs(
    cost: NDArray[np.float64],
    sources: NDArray[np.int64],
    targets: NDArray[np.int64],
    threads: int | None = None,
) -> tuple[NDArray[np.float64], list[NDArray[np.int64]], int]:
    """A* for each pair: (costs, voxel-id paths source..target (empty if none), expanded)."""
    flat, shape = _prep(cost)
    src = np.asarray(sources, dtype=np.int64)
    tgt = np.asarray(targets, dtype=np.int64)
    costs = np.empty(len(src), dtype=np.float64)
    paths: list[NDArray[np.int64]] = [np.zeros(0, dtype=np.int64)] * len(src)
    chunks = _chunks(len(src), threads or default_threads(len(flat)))

    def work(idx: NDArray[np.int64]) -> int:
        c, found, expanded = astar_kernel(flat, shape, src[idx], tgt[idx])
        costs[idx] = c
        for q, p in enumerate(idx):
            paths[int(p)] = found[q]
        return expanded

    return costs, paths, _run(work, chunks)


def voxel_ids(shape: tuple[int, int, int], voxels: NDArray[np.int64]) -> NDArray[np.int64]:
    """Flat ids of (n, 3) voxel indices (C order, as the kernels use)."""
    v = np.asarray(voxels, dtype=np.int64).reshape(-1, 3)
    return (v[:, 0] * shape[1] + v[:, 1]) * shape[2] + v[:, 2]


def voxel_indices(shape: tuple[int, int, int], ids: NDArray[np.int64]) -> NDArray[np.int64]:
    """(n, 3) voxel indices of flat ids."""
    i, j, k = np.unravel_index(np.asarray(ids, dtype=np.int64), shape)
    return np.stack([i, j, k], axis=1).astype(np.int64)
