"""Shortest D*+ paths on the implicit 26-connected voxel grid (kernels in
gcs.planning.search_kernel).

Two searches share one kernel: a multi-target search from one source that stops once every
target is settled (a whole row of the cost matrix; guided by the nearest unsettled target
when there are few targets, plain Dijkstra otherwise), and A* for one pair. The heuristic
towards a target t is ``h(v) = 2 x octile(v, t) + min(X_t(v), M_t)``: X_t is the least
*excess* (edge cost minus 2 x step length, >= 0) of a path from v to t, known exactly on
the escape ball of t (a Dijkstra in the excess metric from t until it settles a free voxel
or ESCAPE_CAP voxels), M_t the last value it settled (every voxel outside has X_t >= M_t).
Admissible and consistent: a path costs 2 x its length (>= 2 x octile) plus its excess
(>= X_t), and for an edge (u, w) h(u) - h(w) <= 2 |uw| + excess(u, w) = edge(u, w), since
octile and min(X_t, M_t) each change by at most their part of the edge. So a start or
goal deep in a risk zone or in unknown space no longer makes A* flood every cheaper voxel.
Ties of f are broken towards larger g, which keeps A* from flooding plateaus.

The grid is never turned into a graph: a search needs per voxel 8 B (g) + 2 B (generation
stamp) + 4 B (heap slot), allocated once per batch and reused through the stamp. Batches
run on all cores through Python threads (the kernels release the GIL).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numpy.typing import NDArray

from gcs.planning.kernels import kernel

__all__ = [
    "SQRT2",
    "SQRT3",
    "Workspace",
    "Workspaces",
    "astar_pairs",
    "multi_target_costs",
    "voxel_ids",
]

SQRT2 = math.sqrt(2.0)
SQRT3 = math.sqrt(3.0)
STAMP_MAX = np.iinfo(np.int16).max
"""Searches per workspace before the stamps are cleared."""
MAX_HEURISTIC_TARGETS = 32
"""Multi-target searches use the min-over-targets A* heuristic up to this many targets."""
ESCAPE_CAP = 4096
"""Voxels an escape ball may settle (a risk cube of radius 2 holds 125)."""

Balls = tuple[
    NDArray[np.int64],
    NDArray[np.int64],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.int64],
]
"""Escape balls of a search's targets: (starts, sorted ids, excess, M, boxes), see _escape."""
NO_BALLS: Balls = (
    np.zeros(1, np.int64),
    np.zeros(0, np.int64),
    np.zeros(0, np.float64),
    np.zeros(0, np.float64),
    np.zeros((0, 6), np.int64),
)


class Workspace:
    """Per-thread search arrays (14 bytes per voxel), reused across searches via the stamp."""

    def __init__(self, nvox: int) -> None:
        self.g = np.empty(nvox, np.float64)
        self.stamp = np.zeros(nvox, np.int16)
        self.pos = np.empty(nvox, np.int32)
        self.heap = (
            np.empty(4096, np.float64),
            np.empty(4096, np.float64),
            np.empty(4096, np.int32),
        )
        self.gen = 0
        self.expanded = 0
        self.open_size = 0
        """Voxels left open by the last search (heap entries 0 .. open_size - 1)."""
        self._last: tuple[NDArray[np.float64], NDArray[np.int64], int] | None = None

    def run(
        self,
        cost: NDArray[np.float64],
        shape: NDArray[np.int64],
        src: int,
        targets: NDArray[np.int64],
        use_h: bool,
    ) -> NDArray[np.float64]:
        """One search; costs of the sorted distinct targets (inf where unreachable)."""
        if self.gen + len(targets) + 1 >= STAMP_MAX:
            self.stamp[:] = 0
            self.gen = 0
        balls: Balls = NO_BALLS
        if use_h:
            balls, *heap = kernel("balls")(
                cost, shape, targets, ESCAPE_CAP, self.g, self.stamp, self.pos, self.gen + 1,
                *self.heap,
            )  # fmt: skip
            self.heap = (heap[0], heap[1], heap[2])
            self.gen += len(targets)
        self.gen += 1
        hf, hg, hn, expanded, self.open_size = kernel("search")(
            cost,
            shape,
            src,
            targets,
            use_h,
            balls,
            self.g,
            self.stamp,
            self.pos,
            self.gen,
            *self.heap,
        )
        self.heap = (hf, hg, hn)
        self.expanded += int(expanded)
        self._last = (cost, shape, src)
        got: NDArray[np.float64] = kernel("settled")(
            self.g, self.stamp, self.pos, self.gen, targets
        )
        return got

    def path_to(self, target: int) -> NDArray[np.int64]:
        """Path (voxel ids, source first) of the last search to a target it settled."""
        assert self._last is not None
        cost, shape, src = self._last
        path: NDArray[np.int64] = kernel("trace")(
            cost, shape, self.g, self.stamp, self.pos, self.gen, src, target
        )
        return path


class Workspaces:
    """Workspaces kept for the next batch of searches on the same grid (the lazy matrix's rounds).

    A fresh workspace's pages are faulted in again by its first searches, which costs as much
    as the short searches of a late round; a kept one only needs a new stamp.
    """

    def __init__(self, nvox: int) -> None:
        self.nvox = nvox
        self._free: list[Workspace] = []

    def take(self) -> Workspace:
        """A kept workspace, or a new one (thread-safe: list pop and append)."""
        try:
            return self._free.pop()
        except IndexError:
            return Workspace(self.nvox)

    def give(self, ws: Workspace) -> None:
        """Keep a workspace for later searches."""
        self._free.append(ws)


def multi_target_kernel(
    cost: NDArray[np.float64],
    shape: NDArray[np.int64],
    sources: NDArray[np.int64],
    targets: NDArray[np.int64],
    use_h: bool,
    paths: dict[tuple[int, int], NDArray[np.int64]] | None = None,
) -> tuple[NDArray[np.float64], int]:
    """Costs (len(sources), len(targets)) of multi-target searches, one thread; expanded.

    With ``paths`` given, the path (source first) of every reachable (s, t) index pair is
    stored in it, traced from the search that found it.
    """
    ws = Workspace(len(cost))
    distinct, inverse = np.unique(targets, return_inverse=True)
    out = np.empty((len(sources), len(targets)), np.float64)
    for s, src in enumerate(sources):
        out[s] = ws.run(cost, shape, int(src), distinct, use_h)[inverse]
        if paths is not None:
            for t, dst in enumerate(targets):
                if out[s, t] < np.inf:
                    paths[(s, t)] = ws.path_to(int(dst))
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


PARALLEL_WORK_VOXELS = 400_000
"""Batches smaller than this (grid voxels x searches) run on one thread: start-up costs more."""


def default_threads(nvox: int, searches: int) -> int:
    """Worker threads for a batch of searches: the machine's cores, one for small batches."""
    return 1 if nvox * searches < PARALLEL_WORK_VOXELS else max(1, os.cpu_count() or 1)


def _chunks(n: int, parts: int) -> list[NDArray[np.int64]]:
    """Interleaved index chunks (balances searches of different lengths)."""
    return [np.arange(p, n, parts, dtype=np.int64) for p in range(min(parts, n))]


def _run(work: Callable[[NDArray[np.int64]], int], chunks: list[NDArray[np.int64]]) -> int:
    """Run the chunks (on threads when there are several); total voxels expanded."""
    if len(chunks) <= 1:
        return sum(work(c) for c in chunks)
    with ThreadPoolExecutor(len(chunks)) as pool:
        return sum(pool.map(work, chunks))


def prep_costs(cost: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    flat = np.ascontiguousarray(cost, dtype=np.float64).reshape(-1)
    return flat, np.asarray(cost.shape, dtype=np.int64)


def multi_target_costs(
    cost: NDArray[np.float64],
    sources: NDArray[np.int64],
    targets: NDArray[np.int64],
    threads: int | None = None,
    paths: dict[tuple[int, int], NDArray[np.int64]] | None = None,
) -> tuple[NDArray[np.float64], int]:
    """Cost from every source voxel id to every target voxel id; (matrix, voxels expanded).

    With up to MAX_HEURISTIC_TARGETS distinct targets each search is an A* guided by the
    nearest unsettled target; with more, the heuristic costs more than it saves: Dijkstra.
    ``paths``: filled with the path of every reachable (source index, target index) pair.
    """
    flat, shape = prep_costs(cost)
    src = np.asarray(sources, dtype=np.int64)
    tgt = np.asarray(targets, dtype=np.int64)
    out = np.empty((len(src), len(tgt)), dtype=np.float64)
    use_h = len(np.unique(tgt)) <= MAX_HEURISTIC_TARGETS
    chunks = _chunks(len(src), threads or default_threads(len(flat), len(src)))

    def work(idx: NDArray[np.int64]) -> int:
        found: dict[tuple[int, int], NDArray[np.int64]] | None = None if paths is None else {}
        rows, expanded = multi_target_kernel(flat, shape, src[idx], tgt, use_h, found)
        out[idx] = rows
        if paths is not None and found is not None:
            paths.update({(int(idx[s]), t): p for (s, t), p in found.items()})
        return expanded

    return out, _run(work, chunks)


def astar_pairs(
    cost: NDArray[np.float64],
    sources: NDArray[np.int64],
    targets: NDArray[np.int64],
    threads: int | None = None,
) -> tuple[NDArray[np.float64], list[NDArray[np.int64]], int]:
    """A* for each pair: (costs, voxel-id paths source..target (empty if none), expanded)."""
    flat, shape = prep_costs(cost)
    src = np.asarray(sources, dtype=np.int64)
    tgt = np.asarray(targets, dtype=np.int64)
    costs = np.empty(len(src), dtype=np.float64)
    paths: list[NDArray[np.int64]] = [np.zeros(0, dtype=np.int64)] * len(src)
    chunks = _chunks(len(src), threads or default_threads(len(flat), len(src)))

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
