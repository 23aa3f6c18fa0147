"""Search optimality against an independent plain Dijkstra, multi-target == A*, lazy == full."""

from __future__ import annotations

import heapq
import itertools
import math

import numpy as np
import pytest

from gcs.mission.spec import PlannerSpec
from gcs.planning.assign import solve_assignment
from gcs.planning.costmatrix import full_matrix, lazy_matrix, lower_bounds
from gcs.planning.costmodel import cell_costs, path_cost
from gcs.planning.search import (
    astar_pairs,
    multi_target_costs,
    multi_target_kernel,
    voxel_ids,
    voxel_indices,
)

STEPS = [s for s in itertools.product((-1, 0, 1), repeat=3) if s != (0, 0, 0)]


def oracle(cost: np.ndarray, src: tuple[int, int, int]) -> dict[tuple[int, int, int], float]:
    """Plain heapq Dijkstra over the 26-connected grid, edges (1 + (ca + cb) / 2) * |step|."""
    dist = {src: 0.0}
    heap = [(0.0, src)]
    done: set[tuple[int, int, int]] = set()
    while heap:
        d, v = heapq.heappop(heap)
        if v in done:
            continue
        done.add(v)
        for s in STEPS:
            w = (v[0] + s[0], v[1] + s[1], v[2] + s[2])
            if not all(0 <= w[a] < cost.shape[a] for a in range(3)) or not np.isfinite(cost[w]):
                continue
            nd = d + (1.0 + (cost[v] + cost[w]) / 2.0) * math.sqrt(sum(x * x for x in s))
            if nd < dist.get(w, math.inf):
                dist[w] = nd
                heapq.heappush(heap, (nd, w))
    return dist


def random_map(seed: int, shape: tuple[int, int, int] = (9, 8, 5)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    occ = np.zeros(shape, dtype=np.int8)
    occ[rng.random(shape) < 0.22] = 1
    occ[rng.random(shape) < 0.05] = -1
    return occ


def free_voxels(cost: np.ndarray, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    cells = np.argwhere(np.isfinite(cost))
    return cells[rng.choice(len(cells), size=n, replace=False)]


@pytest.mark.parametrize("seed", range(6))
def test_searches_match_the_oracle_on_random_maps(seed: int) -> None:
    cost = cell_costs(
        random_map(seed), PlannerSpec(risk_radius_vox=1 + seed % 2, unknown_cost=50.0)
    )
    pts = free_voxels(cost, 8, seed)
    sources, targets = pts[:3], pts[3:]
    sid, tid = voxel_ids(cost.shape, sources), voxel_ids(cost.shape, targets)
    want = np.array(
        [[oracle(cost, tuple(s)).get(tuple(t), math.inf) for t in targets] for s in sources]
    )
    flat, shape = cost.reshape(-1), np.asarray(cost.shape, dtype=np.int64)
    for use_h in (True, False):
        got, _ = multi_target_kernel(flat, shape, sid, tid, use_h)
        np.testing.assert_allclose(got, want, rtol=1e-12)
    mt, _ = multi_target_costs(cost, sid, tid, threads=2)
    np.testing.assert_allclose(mt, want, rtol=1e-12)
    src = np.repeat(sid, len(tid))
    dst = np.tile(tid, len(sid))
    pc, paths, _ = astar_pairs(cost, src, dst, threads=2)
    np.testing.assert_allclose(pc.reshape(want.shape), want, rtol=1e-12)
    for q, path in enumerate(paths):
        if not np.isfinite(pc[q]):
            assert len(path) == 0
            continue
        vox = voxel_indices(cost.shape, path)
        assert path[0] == src[q] and path[-1] == dst[q]
        assert np.all(np.abs(np.diff(vox, axis=0)).max(axis=1) == 1)  # 26-neighbour steps
        assert np.all(np.isfinite(cost[vox[:, 0], vox[:, 1], vox[:, 2]]))
        assert path_cost(cost, vox) == pytest.approx(pc[q], rel=1e-12)


def test_enclosed_voxel_is_unreachable_not_a_big_number() -> None:
    occ = np.zeros((7, 7, 7), dtype=np.int8)
    occ[2:5, 2:5, 2:5] = 1
    occ[3, 3, 3] = 0
    cost = cell_costs(occ, PlannerSpec())
    sid = voxel_ids(cost.shape, np.array([[0, 0, 0]]))
    tid = voxel_ids(cost.shape, np.array([[3, 3, 3], [6, 6, 6]]))
    m, _ = multi_target_costs(cost, sid, tid)
    assert math.isinf(m[0, 0]) and np.isfinite(m[0, 1])
    c, paths, _ = astar_pairs(cost, sid, tid[:1])
    assert math.isinf(c[0]) and len(paths[0]) == 0


def test_same_voxel_costs_zero() -> None:
    cost = cell_costs(np.zeros((3, 3, 3), dtype=np.int8), PlannerSpec())
    c, paths, _ = astar_pairs(cost, np.array([4]), np.array([4]))
    assert c[0] == 0.0 and list(paths[0]) == [4]


@pytest.mark.parametrize("seed", range(4))
def test_lower_bounds_are_admissible(seed: int) -> None:
    cost = cell_costs(random_map(seed), PlannerSpec())
    pts = free_voxels(cost, 10, seed)
    full = full_matrix(cost, pts[:5], pts[5:])
    lb = lower_bounds(cost, pts[:5], pts[5:])
    assert np.all(lb <= full.costs + 1e-9)


@pytest.mark.parametrize(
    ("seed", "objective"), [(s, o) for s in range(5) for o in ("sum", "bottleneck")]
)
def test_lazy_equals_full_assignment(seed: int, objective: str) -> None:
    cost = cell_costs(random_map(seed + 10, (12, 10, 5)), PlannerSpec())
    pts = free_voxels(cost, 13, seed)
    starts, goals = pts[:6], pts[6:]  # rectangular: 6 agents, 7 goals

    def solve(m: np.ndarray):  # type: ignore[no-untyped-def]
        return solve_assignment(m, objective, allow_partial=True)  # type: ignore[arg-type]

    full = full_matrix(cost, starts, goals)
    want = solve(full.costs)
    lazy, got = lazy_matrix(cost, starts, goals, solve)
    assert got.total_cost == pytest.approx(want.total_cost, rel=1e-12)
    assert got.max_cost == pytest.approx(want.max_cost, rel=1e-12)
    assert len(got.pairs) == len(want.pairs)
    for i, j in got.pairs:
        assert lazy.exact[i, j]
        assert lazy.costs[i, j] == pytest.approx(full.costs[i, j], rel=1e-12)
    assert np.all(lazy.costs[~lazy.exact] <= full.costs[~lazy.exact] + 1e-9)


def test_stamps_wrap_around_without_stale_entries() -> None:
    from gcs.planning.search import STAMP_MAX, Workspace

    cost = cell_costs(random_map(3), PlannerSpec())
    pts = voxel_ids(cost.shape, free_voxels(cost, 4, 3))
    flat, shape = cost.reshape(-1), np.asarray(cost.shape, dtype=np.int64)
    ws = Workspace(len(flat))
    want = ws.run(flat, shape, int(pts[0]), np.sort(pts[1:]), True)
    ws.gen = STAMP_MAX - 1  # the next searches cross the wrap
    for _ in range(3):
        got = ws.run(flat, shape, int(pts[0]), np.sort(pts[1:]), True)
        np.testing.assert_array_equal(got, want)
        path = ws.path_to(int(np.sort(pts[1:])[0]))
        assert path[0] == pts[0]
    assert ws.gen < STAMP_MAX
