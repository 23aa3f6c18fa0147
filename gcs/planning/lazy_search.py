"""Searches of the lazy cost matrix: one A* per agent row, and the bounds they prove.

:func:`astar_rows` runs one search per agent towards all the goals the assignment picked
for it, and reads off what else that search proved (exact costs of goals it settled on the
way, frontier bounds for the others). :func:`escape_excess` bounds every pair's cost above
``2 x octile`` from the escape balls of its endpoints (see :mod:`gcs.planning.search`).
"""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numpy.typing import NDArray

from gcs.planning.kernels import kernel
from gcs.planning.search import (
    ESCAPE_CAP,
    MAX_HEURISTIC_TARGETS,
    STAMP_MAX,
    Workspace,
    Workspaces,
    default_threads,
    prep_costs,
)

FRONTIER_MIN_EXPANDED = 4096
"""Frontier bounds only from searches at least this big: a small search proves little more
than the octile bound, and the bound costs (open voxels x goals)."""


def astar_rows(
    cost: NDArray[np.float64],
    sources: NDArray[np.int64],
    wanted: list[NDArray[np.int64]],
    watch: NDArray[np.int64],
    threads: int | None = None,
    pool: Workspaces | None = None,
    effort: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], dict[tuple[int, int], NDArray[np.int64]], int]:
    """One A* per source towards all of its wanted target ids at once.

    Every watched id the search settled on the way gets its exact cost for free (the
    heuristic is consistent); every other one a frontier bound
    (:mod:`gcs.planning.bound_kernel`) when
    the search was big enough to prove one (else 0: no information).
    Returns (exact costs (sources, watch), inf where not settled; lower bounds (sources,
    watch); paths by (source index, wanted id); voxels expanded). ``pool``: workspaces to
    reuse (and keep for the next call). Rows are handed to the threads one at a time, the
    largest ``effort`` (an estimate, e.g. the cost bound of the row's pairs) first, so one
    long search does not leave a core idle at the end of a round.
    """
    flat, shape = prep_costs(cost)
    src = np.asarray(sources, dtype=np.int64)
    seen = np.asarray(watch, dtype=np.int64)
    tail = 0.5 * (flat[seen] - 1.0)
    out = np.full((len(src), len(seen)), np.inf)
    bounds = np.zeros((len(src), len(seen)))
    paths: dict[tuple[int, int], NDArray[np.int64]] = {}
    n_threads = min(len(src), threads or default_threads(len(flat), len(src)))
    spaces = pool if pool is not None else Workspaces(len(flat))
    order = np.argsort(-effort, kind="stable") if effort is not None else np.arange(len(src))
    queue = iter(order.tolist())
    lock = threading.Lock()

    def next_row() -> int | None:
        with lock:
            return next(queue, None)

    def work(worker: int) -> int:  # one call per thread; worker unused
        ws = spaces.take()
        start = ws.expanded
        while (r := next_row()) is not None:
            targets = np.unique(wanted[int(r)])
            use_h = len(targets) <= MAX_HEURISTIC_TARGETS
            before = ws.expanded
            got = ws.run(flat, shape, int(src[r]), targets, use_h)
            out[r] = kernel("settled")(ws.g, ws.stamp, ws.pos, ws.gen, seen)
            if ws.expanded - before >= FRONTIER_MIN_EXPANDED:
                _, hg, hn = ws.heap
                bounds[r] = kernel("frontier_bounds")(hg, hn, ws.open_size, shape, seen, tail)
            for t, c in zip(targets, got, strict=True):
                if c < np.inf:
                    paths[(int(r), int(t))] = ws.path_to(int(t))
        spaces.give(ws)
        return ws.expanded - start

    if n_threads <= 1:
        expanded = work(0)
    else:
        with ThreadPoolExecutor(n_threads) as threads_pool:
            expanded = sum(threads_pool.map(work, range(n_threads)))
    return out, np.minimum(bounds, out), paths, expanded


def escape_excess(
    cost: NDArray[np.float64],
    sources: NDArray[np.int64],
    targets: NDArray[np.int64],
    octile: NDArray[np.float64],
    pool: Workspaces | None = None,
) -> NDArray[np.float64]:
    """Lower bound (S, T) of every path's cost above ``2 x octile distance``, from escape balls.

    The excess of a path (its cost minus 2 x its length) is at least min(X_t(s), M_t) for
    the ball of t and min(X_s(t), M_s) for the ball of s. A path through a free voxel also
    pays M_s before its first free voxel and M_t after its last (every free voxel has
    X >= M); one through costly voxels only pays (c_min - 1) per unit of length.
    """
    flat, shape = prep_costs(cost)
    src = np.asarray(sources, dtype=np.int64)
    tgt = np.asarray(targets, dtype=np.int64)
    ws = pool.take() if pool is not None else Workspace(len(flat))
    ends = np.unique(np.concatenate([src, tgt]))
    if ws.gen + len(ends) + 1 >= STAMP_MAX:
        ws.stamp[:] = 0
        ws.gen = 0
    (start, ids, xs, m, _), *heap = kernel("balls")(
        flat, shape, ends, ESCAPE_CAP, ws.g, ws.stamp, ws.pos, ws.gen + 1, *ws.heap
    )
    ws.heap = (heap[0], heap[1], heap[2])
    ws.gen += len(ends)
    if pool is not None:
        pool.give(ws)

    def excess(frm: NDArray[np.int64], to: NDArray[np.int64]) -> NDArray[np.float64]:
        out = np.empty((len(frm), len(to)), np.float64)
        for c, t in enumerate(np.searchsorted(ends, to)):
            ball = ids[start[t] : start[t + 1]]
            q = np.minimum(np.searchsorted(ball, frm), len(ball) - 1)
            inside = ball[q] == frm
            out[:, c] = np.where(inside, xs[start[t] + q], m[t])
        return out

    one_side = np.maximum(excess(src, tgt), excess(tgt, src).T)
    both = m[np.searchsorted(ends, src)][:, None] + m[np.searchsorted(ends, tgt)][None, :]
    costly = flat[(flat > 1.0) & (flat < np.inf)]
    c_min = float(costly.min()) if costly.size else np.inf
    no_free = np.where(octile > 0.0, (c_min - 1.0) * octile, 0.0)
    return np.asarray(np.maximum(one_side, np.minimum(both, no_free)), dtype=np.float64)
