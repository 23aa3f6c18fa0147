"""The D*+ cost model on hand-computed small grids."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.mission.spec import PlannerSpec
from gcs.planning.costmodel import (
    REFERENCE_OCCUPIED_COST,
    cell_costs,
    edge_cost,
    path_cost,
    risk_layer,
)
from gcs.planning.search import astar_pairs, multi_target_costs, voxel_ids

U = 10000.0


def single_obstacle(n: int = 7) -> np.ndarray:
    occ = np.zeros((n, n, n), dtype=np.int8)
    occ[3, 3, 3] = 1
    return occ


@pytest.mark.parametrize(
    ("offset", "risk"),
    [
        ((1, 0, 0), 3333),
        ((1, 1, 0), 2500),
        ((1, 1, 1), 2000),
        ((2, 0, 0), 1666),
        ((2, 1, 0), 1428),
        ((2, 1, 1), 1250),
        ((2, 2, 0), 1000),
        ((2, 2, 1), 909),
        ((2, 2, 2), 714),
        ((3, 0, 0), 0),
        ((3, 3, 3), 0),
    ],
)
def test_risk_values_around_one_obstacle(offset: tuple[int, int, int], risk: int) -> None:
    occ = single_obstacle()
    cost = cell_costs(occ, PlannerSpec(risk_radius_vox=2, unknown_cost=U))
    for sign in (1, -1):
        i, j, k = (3 + sign * o for o in offset)
        if max(i, j, k) < 7 and min(i, j, k) >= 0:
            assert cost[i, j, k] == risk + 1.0
    assert risk_layer(occ, 2, U)[3 + offset[0], 3 + offset[1], 3 + offset[2]] == (
        risk if offset != (0, 0, 0) else 0
    )


def test_occupied_is_impassable_by_default_and_2e9_in_reference_mode() -> None:
    occ = single_obstacle()
    assert math.isinf(cell_costs(occ, PlannerSpec())[3, 3, 3])
    ref = cell_costs(occ, PlannerSpec(occupied="reference"))
    assert ref[3, 3, 3] == REFERENCE_OCCUPIED_COST == 2e9
    assert ref[4, 3, 3] == 3334.0


def test_maximum_of_several_obstacles_wins() -> None:
    occ = np.zeros((9, 3, 3), dtype=np.int8)
    occ[2, 1, 1] = 1
    occ[5, 1, 1] = 1
    cost = cell_costs(occ, PlannerSpec())
    # voxel 4 is 2 from the first obstacle (1666) and 1 from the second (3333)
    assert cost[4, 1, 1] == 3334.0
    assert cost[3, 1, 1] == 3334.0
    assert cost[7, 1, 1] == 1667.0
    assert cost[8, 1, 1] == 1.0


def test_unknown_voxels_cost_u_and_u_plus_risk() -> None:
    occ = np.zeros((8, 1, 1), dtype=np.int8)
    occ[0, 0, 0] = 1
    occ[1:, 0, 0] = -1
    cost = cell_costs(occ, PlannerSpec(unknown_cost=U))
    assert cost[1, 0, 0] == U + 3333
    assert cost[2, 0, 0] == U + 1666
    assert cost[3, 0, 0] == U


def test_u_equal_one_makes_the_risk_layer_vanish() -> None:
    """The known pitfall: the risk magnitude is tied to U."""
    cost = cell_costs(single_obstacle(), PlannerSpec(unknown_cost=1.0))
    free = np.isfinite(cost)
    assert np.all(cost[free] == 1.0)


def test_radius_zero_has_no_risk() -> None:
    cost = cell_costs(single_obstacle(), PlannerSpec(risk_radius_vox=0))
    assert cost[4, 3, 3] == 1.0


@pytest.mark.parametrize(
    ("target", "expected"),
    [
        ((1, 0, 0), 2.0),
        ((1, 1, 0), 2.0 * math.sqrt(2.0)),
        ((1, 1, 1), 2.0 * math.sqrt(3.0)),
        ((2, 1, 0), 2.0 + 2.0 * math.sqrt(2.0)),
        ((2, 2, 2), 4.0 * math.sqrt(3.0)),
    ],
)
def test_free_space_edge_costs(target: tuple[int, int, int], expected: float) -> None:
    cost = cell_costs(np.zeros((3, 3, 3), dtype=np.int8), PlannerSpec())
    src = voxel_ids((3, 3, 3), np.array([[0, 0, 0]]))
    dst = voxel_ids((3, 3, 3), np.array([target]))
    m, _ = multi_target_costs(cost, src, dst)
    c, _paths, _ = astar_pairs(cost, src, dst)
    assert m[0, 0] == pytest.approx(expected, abs=1e-12)
    assert c[0] == pytest.approx(expected, abs=1e-12)
    assert edge_cost(1.0, 1.0, 1.0) == 2.0


def test_path_through_unknown_costs_u_plus_3() -> None:
    occ = np.array([0, -1, 0], dtype=np.int8).reshape(3, 1, 1)
    cost = cell_costs(occ, PlannerSpec(unknown_cost=U))
    c, paths, _ = astar_pairs(cost, np.array([0]), np.array([2]))
    # two steps: (1 + (1 + U) / 2) each
    assert c[0] == pytest.approx(U + 3.0)
    assert list(paths[0]) == [0, 1, 2]


def test_2d_grid_is_8_connected() -> None:
    occ = np.zeros((4, 4, 1), dtype=np.int8)
    cost = cell_costs(occ, PlannerSpec())
    c, _, _ = astar_pairs(cost, np.array([0]), voxel_ids((4, 4, 1), np.array([[3, 3, 0]])))
    assert c[0] == pytest.approx(6.0 * math.sqrt(2.0))


def test_path_cost_uses_the_current_grid() -> None:
    occ = np.zeros((5, 1, 1), dtype=np.int8)
    cost = cell_costs(occ, PlannerSpec())
    path = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]])
    assert path_cost(cost, path) == 4.0
    occ[4, 0, 0] = 1  # the map changed: voxel 2 is now in the risk zone (distance 2: 1666)
    cost = cell_costs(occ, PlannerSpec())
    assert path_cost(cost, path) == pytest.approx(2.0 + (1.0 + (1.0 + 1667.0) / 2.0))


def test_reference_mode_crosses_walls_at_2e9() -> None:
    occ = np.array([0, 1, 0], dtype=np.int8).reshape(3, 1, 1)
    c, _, _ = astar_pairs(cell_costs(occ, PlannerSpec()), np.array([0]), np.array([2]))
    assert math.isinf(c[0])
    ref = cell_costs(occ, PlannerSpec(occupied="reference", risk_radius_vox=0))
    c, paths, _ = astar_pairs(ref, np.array([0]), np.array([2]))
    assert c[0] == pytest.approx(2.0 * (1.0 + (1.0 + 2e9) / 2.0))
    assert list(paths[0]) == [0, 1, 2]
