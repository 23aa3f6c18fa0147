"""The city-block generator: launch pads never stacked, goals never on a start voxel."""

from __future__ import annotations

from pathlib import Path

from gcs.mission.spec import load_mission
from gcs.planning.citymap import generate_city
from gcs.planning.world import OCCUPIED

ROOT = Path(__file__).resolve().parent.parent


def test_starts_use_distinct_columns_and_goals_avoid_start_voxels() -> None:
    for seed in range(5):
        city = generate_city((40, 40, 12), 1.0, seed=seed, n_agents=30, n_goals=30)
        cols = {(round(p[0], 6), round(p[1], 6)) for p in city.starts_m}
        assert len(cols) == len(city.starts_m)
        start_vox = {city.world.voxel_of(p) for p in city.starts_m}
        assert not start_vox & {city.world.voxel_of(p) for p in city.goals_m}
        for p in (*city.starts_m, *city.goals_m):
            assert city.world.occupancy[city.world.voxel_of(p)] != OCCUPIED


def test_committed_city_mission_has_no_stacked_pads() -> None:
    m = load_mission(ROOT / "missions" / "city_16uav.toml")
    cols = {(a.start_m[0], a.start_m[1]) for a in m.agents}
    assert len(cols) == len(m.agents) == 16


def test_tall_city_endpoints_are_spread_free_and_half_low() -> None:
    import math

    from gcs.planning.citymap import SPREAD_M, generate_tall_city

    city = generate_tall_city(seed=3, n_agents=20, n_goals=20)
    assert city.world.shape == (200, 200, 50)
    for points in (city.starts_m, city.goals_m):
        for a in range(len(points)):
            for b in range(a):
                assert math.dist(points[a], points[b]) >= SPREAD_M - 1e-9
        assert sum(p[2] < 4.0 for p in points) >= 10  # at least half low in the streets
        for p in points:
            assert city.world.occupancy[city.world.voxel_of(p)] != OCCUPIED
    assert len({(p[0], p[1]) for p in city.starts_m}) == 20
    assert not {city.world.voxel_of(p) for p in city.starts_m} & {
        city.world.voxel_of(p) for p in city.goals_m
    }
