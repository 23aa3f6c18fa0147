"""Starts and goals inside risk zones: exact costs without flooding the grid (issue 14).

A 400k-voxel world with 60 box buildings; four starts and four goals are drawn from the
voxels of cell value > 800 (deep in the risk cubes). Before the escape-ball heuristic the
4 x 4 matrix expanded about 1.5 M voxels (full) and 5 M (lazy); the bound here is a tenth
of the former. Costs are checked against plain Dijkstra (no heuristic) from every start.
"""

from __future__ import annotations

import numpy as np
import pytest

from gcs.mission.spec import PlannerSpec
from gcs.planning.assign import solve_assignment
from gcs.planning.costmatrix import full_matrix, lazy_matrix
from gcs.planning.costmodel import cell_costs, path_cost
from gcs.planning.search import multi_target_kernel, voxel_ids, voxel_indices

EXPANDED_BOUND = 150_000
"""Voxels all the searches of one full 4 x 4 matrix may expand (the grid has 400 000)."""
LAZY_EXPANDED_BOUND = 20_000
"""The same for the lazy matrix (its optimal assignment with exact assigned costs): about
12 000 with the escape balls, 2.2 M without them."""


@pytest.fixture(scope="module")
def risky() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    occ = np.zeros((100, 100, 40), dtype=np.int8)
    for _ in range(60):
        x, y = rng.integers(0, 95, 2)
        occ[x : x + rng.integers(2, 5), y : y + rng.integers(2, 5), : rng.integers(3, 25)] = 1
    cost = cell_costs(occ, PlannerSpec())
    pick = np.random.default_rng(0)
    zone = np.argwhere((cost > 800) & np.isfinite(cost))
    ends = zone[pick.choice(len(zone), 8, replace=False)]
    starts, goals = ends[:4], ends[4:]
    flat, shape = cost.reshape(-1), np.asarray(cost.shape, dtype=np.int64)
    sid, gid = voxel_ids(cost.shape, starts), voxel_ids(cost.shape, goals)
    oracle, _ = multi_target_kernel(flat, shape, sid, gid, False)
    return cost, starts, goals, oracle


def test_full_matrix_in_risk_zones_is_exact_without_flood(risky) -> None:  # type: ignore[no-untyped-def]
    cost, starts, goals, oracle = risky
    assert np.all(cost[tuple(starts.T)] > 800) and np.all(cost[tuple(goals.T)] > 800)
    m = full_matrix(cost, starts, goals)
    np.testing.assert_allclose(m.costs, oracle, rtol=1e-12)
    assert m.expanded < EXPANDED_BOUND
    # the matrix keeps every path it found: start first, and its cost is the entry's
    assert set(m.paths) == {(i, j) for i in range(4) for j in range(4)}
    for (i, j), path in m.paths.items():
        vox = voxel_indices(cost.shape, path)
        assert list(vox[0]) == list(starts[i]) and list(vox[-1]) == list(goals[j])
        assert path_cost(cost, vox) == pytest.approx(m.costs[i, j], rel=1e-12)


def test_lazy_matrix_in_risk_zones_is_exact_without_flood(risky) -> None:  # type: ignore[no-untyped-def]
    cost, starts, goals, oracle = risky
    m, asg = lazy_matrix(cost, starts, goals, solve_assignment)
    want = solve_assignment(oracle)
    assert asg.total_cost == pytest.approx(want.total_cost, rel=1e-12)
    assert np.all(m.costs[m.exact] == pytest.approx(oracle[m.exact], rel=1e-12))
    assert np.all(m.costs[~m.exact] <= oracle[~m.exact] + 1e-9)
    assert m.expanded < LAZY_EXPANDED_BOUND


def test_full_mode_plans_paths_without_searching_again(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    from pathlib import Path

    import gcs.planning.plan
    from gcs.mission.spec import load_mission

    def no_search(*_: object) -> None:
        raise AssertionError("the paths stage searched again")

    monkeypatch.setattr(gcs.planning.plan, "astar_pairs", no_search)
    mission = load_mission(Path(__file__).resolve().parents[1] / "missions" / "paper_4uav.toml")
    result = gcs.planning.plan.plan_mission(mission, full_matrix=True)
    assert len(result.paths) == 4


def test_lazy_equals_full_on_the_tall_city() -> None:
    from gcs.planning.citymap import generate_tall_city

    city = generate_tall_city(seed=1, n_agents=8, n_goals=8)
    w = city.world
    cost = cell_costs(w.occupancy, PlannerSpec())
    starts = np.array([w.voxel_of(p) for p in city.starts_m])
    goals = np.array([w.voxel_of(p) for p in city.goals_m])
    full = full_matrix(cost, starts, goals)
    lazy, asg = lazy_matrix(cost, starts, goals, solve_assignment)
    assert asg.total_cost == pytest.approx(solve_assignment(full.costs).total_cost, rel=1e-12)
    assert np.all(lazy.costs[lazy.exact] == pytest.approx(full.costs[lazy.exact], rel=1e-12))
    assert np.all(lazy.costs[~lazy.exact] <= full.costs[~lazy.exact] + 1e-9)


def test_rows_prove_exact_costs_and_admissible_frontier_bounds(risky, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    import gcs.planning.lazy_search
    from gcs.planning.lazy_search import astar_rows

    cost, starts, goals, oracle = risky
    monkeypatch.setattr(gcs.planning.lazy_search, "FRONTIER_MIN_EXPANDED", 0)  # bound every search
    sid, gid = voxel_ids(cost.shape, starts), voxel_ids(cost.shape, goals)
    wanted = [gid[[i]] for i in range(4)]  # agent i searches only for goal i
    exact, bounds, paths, _ = astar_rows(cost, sid, wanted, gid, threads=2)
    np.testing.assert_allclose(np.diag(exact), np.diag(oracle), rtol=1e-12)
    settled = np.isfinite(exact)
    np.testing.assert_allclose(exact[settled], oracle[settled], rtol=1e-12)
    assert np.all(bounds <= oracle + 1e-9)
    assert np.any(bounds[~settled] > 0.0)  # the frontier proved something
    assert set(paths) == {(i, int(gid[i])) for i in range(4)}
