"""Voxel world: rasterisation, indexing, clearance, .bt round trip through OctoMap, .npz."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import octomap
import pytest
from scipy.ndimage import distance_transform_edt

from gcs.errors import MapError
from gcs.mission.spec import Box, Cylinder, PlannerSpec, WorldSpec
from gcs.planning.costmodel import cell_costs
from gcs.planning.octomap_io import read_bt_grid, write_bt_grid
from gcs.planning.world import VoxelWorld


def spec(obstacles: tuple = (), map_path: Path | None = None) -> WorldSpec:  # type: ignore[type-arg]
    return WorldSpec(
        (-1.2, -0.8, 0.0), (1.2, 1.6, 1.2), 0.4, map_path=map_path, obstacles=obstacles
    )


def test_shape_and_indexing_match_the_world_spec() -> None:
    s = spec()
    w = VoxelWorld.from_spec(s)
    assert w.shape == s.shape == (6, 6, 3)
    for idx in itertools.product(range(6), range(6), range(3)):
        c = w.voxel_center(idx)
        assert c == pytest.approx(s.voxel_center(idx))
        assert w.voxel_of(c) == s.voxel_of(c) == idx
    assert w.in_bounds((1.19, 1.59, 1.19)) and not w.in_bounds((1.21, 0.0, 0.5))
    assert not w.in_bounds((-1.21, 0.0, 0.5))


def test_rasterisation_marks_voxels_whose_centre_is_inside() -> None:
    rng = np.random.default_rng(3)
    obstacles: list[Box | Cylinder] = [
        Box((-0.2, -0.2, 0.2), (0.6, 0.2, 0.6)),  # faces exactly on voxel centres: closed box
        Cylinder((0.5, 1.0), 0.45, (0.0, 1.0)),
    ]
    for _ in range(6):
        lo = rng.uniform(-1.3, 1.3, 3)
        obstacles.append(Box(tuple(lo), tuple(lo + rng.uniform(0, 0.9, 3))))  # type: ignore[arg-type]
        obstacles.append(
            Cylinder(tuple(rng.uniform(-1, 1.5, 2)), float(rng.uniform(0.1, 0.7)), (0.1, 0.9))  # type: ignore[arg-type]
        )
    s = spec(tuple(obstacles))
    w = VoxelWorld.from_spec(s)
    for idx in itertools.product(*(range(n) for n in w.shape)):
        inside = any(o.contains(s.voxel_center(idx)) for o in obstacles)
        assert w.occupancy[idx] == (1 if inside else 0), idx
    box_only = VoxelWorld.from_spec(spec((Box((-0.3, -0.3, 0.1), (0.7, 0.3, 0.7)),)))
    # centres x in {-0.2, 0.2, 0.6}, y in {-0.2, 0.2}, z in {0.2, 0.6}
    assert int(box_only.occupancy.sum()) == 3 * 2 * 2


def test_clearance_is_the_euclidean_distance_to_occupied_centres() -> None:
    rng = np.random.default_rng(0)
    occ = (rng.random((9, 7, 5)) < 0.1).astype(np.int8)
    w = VoxelWorld(occ, (0.0, 0.0, 0.0), 0.4)
    want = distance_transform_edt(occ != 1, sampling=0.4)
    np.testing.assert_allclose(w.clearance_m(), want, rtol=1e-6)
    empty = VoxelWorld(np.zeros((3, 3, 3), np.int8), (0.0, 0.0, 0.0), 1.0)
    assert np.all(np.isinf(empty.clearance_m()))


def random_grid(shape: tuple[int, int, int], seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.choice(np.array([-1, 0, 1], dtype=np.int8), size=shape, p=[0.3, 0.5, 0.2])


def test_bt_round_trip_keeps_free_occupied_and_unknown(tmp_path: Path) -> None:
    grid = random_grid((10, 8, 6), 1)
    grid[:4, :4, :4] = 0  # a large uniform block: OctoMap prunes it into a bigger leaf
    origin = (-2.0, -1.6, -0.8)  # multiples of 0.4: grid aligned with OctoMap's voxels
    path = tmp_path / "map.bt"
    write_bt_grid(path, grid, origin, 0.4)
    assert path.read_bytes().startswith(b"# Octomap OcTree binary file")
    tree = octomap.OcTree(b"x")  # the real library reads it back
    assert tree.readBinary(str(path).encode())
    assert tree.getResolution() == pytest.approx(0.4)
    assert any(leaf.getSize() > 0.5 for leaf in tree.begin_leafs())  # pruned leaves exist
    back = read_bt_grid(path, origin, 0.4, grid.shape)
    np.testing.assert_array_equal(back, grid)


def test_world_from_a_bt_map_plus_obstacles(tmp_path: Path) -> None:
    s = spec()
    grid = random_grid(s.shape, 2)
    path = tmp_path / "m.bt"
    write_bt_grid(path, grid, s.bounds_min_m, s.resolution_m)
    box = Box((-1.2, -0.8, 0.0), (-0.8, -0.4, 0.4))
    w = VoxelWorld.from_spec(spec((box,), path))
    want = grid.copy()
    want[0:1, 0:1, 0:1] = 1
    np.testing.assert_array_equal(w.occupancy, want)


def test_bt_errors(tmp_path: Path) -> None:
    fake = tmp_path / "fake.bt"
    fake.write_text("hello")
    with pytest.raises(MapError, match="not an OctoMap"):
        read_bt_grid(fake, (0.0, 0.0, 0.0), 0.4, (2, 2, 2))
    with pytest.raises(MapError, match="does not exist"):
        read_bt_grid(tmp_path / "none.bt", (0.0, 0.0, 0.0), 0.4, (2, 2, 2))


def test_npz_export_contents_and_indexing(tmp_path: Path) -> None:
    s = spec((Box((-0.2, -0.2, 0.2), (0.2, 0.2, 0.6)),))
    w = VoxelWorld.from_spec(s)
    w.occupancy[5, 5, 2] = -1
    cost = cell_costs(w.occupancy, PlannerSpec())
    path = tmp_path / "grid.npz"
    w.save_npz(path, cost)
    with np.load(path) as data:
        assert set(data.files) == {"cell_cost", "occupancy", "origin_m", "resolution_m"}
        assert data["cell_cost"].dtype == np.float64 and data["cell_cost"].shape == w.shape
        assert data["occupancy"].dtype == np.int8
        occ, origin, res = data["occupancy"], data["origin_m"], float(data["resolution_m"])
        assert np.all(np.isinf(data["cell_cost"][occ == 1]))
        assert data["cell_cost"][5, 5, 2] == 10000.0
        for idx in map(tuple, np.argwhere(occ == 1)):
            centre = origin + (np.asarray(idx) + 0.5) * res
            assert s.obstacles[0].contains(tuple(centre))  # type: ignore[arg-type]


def test_bt_read_at_a_finer_resolution_samples_the_containing_leaf(tmp_path: Path) -> None:
    grid = random_grid((4, 3, 2), 5)
    path = tmp_path / "coarse.bt"
    write_bt_grid(path, grid, (0.0, 0.0, 0.0), 0.4)
    fine = read_bt_grid(path, (0.0, 0.0, 0.0), 0.2, (8, 6, 4))
    want = grid.repeat(2, axis=0).repeat(2, axis=1).repeat(2, axis=2)
    np.testing.assert_array_equal(fine, want)


def test_voxel_centre_on_a_box_face_counts_as_inside() -> None:
    """A centre computed as 0.6000000000000001 must not slip out of a face at 0.6."""
    s = WorldSpec(
        (-1.2, -1.2, 0.0), (1.2, 1.2, 0.4), 0.4, obstacles=(Box((0.2, -0.2, 0.0), (0.6, 0.2, 0.4)),)
    )
    world = VoxelWorld.from_spec(s)
    i = 4
    assert world.axis_centres(0)[i] > 0.6  # rounding error puts the centre just outside
    assert world.occupancy[i, 2, 0] == 1
    assert s.obstacles[0].contains(s.voxel_center((i, 2, 0)))


def test_cell_costs_are_cached_per_cost_model_until_invalidated() -> None:
    from dataclasses import replace

    occ = np.zeros((12, 12, 6), dtype=np.int8)
    occ[5:7, 5:7, :3] = 1
    world = VoxelWorld(occ, (0.0, 0.0, 0.0), 1.0)
    planner = PlannerSpec()
    first = world.cell_costs(planner)
    np.testing.assert_array_equal(first, cell_costs(occ, planner))
    assert world.cell_costs(planner) is first  # a re-plan on the same world reuses it
    other = world.cell_costs(replace(planner, risk_radius_vox=1))
    assert other is not first and not np.array_equal(other, first)
    world.occupancy[0, 0, 0] = 1
    world.invalidate()
    again = world.cell_costs(planner)
    assert again is not first and np.isinf(again[0, 0, 0])
