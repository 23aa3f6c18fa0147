"""In-process tests of the honest simulator's pure parts: the height-map ground and its
consistency with the crash check, vehicle-vehicle contact and the shared board, the
disturbance model and the plant's wind, and sitl-sim's disturbance flags."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gcs.mission.spec import Box, WorldSpec
from gcs.planning.world import VoxelWorld
from sitl_sim.dynamics.contact import ABSENT, IN_AIR, ON_GROUND, contacts
from sitl_sim.dynamics.contact_board import COLUMNS, ContactBoard
from sitl_sim.dynamics.crash_check import CrashChecker
from sitl_sim.dynamics.disturbance import GPS_NOISE_TAU_S, DisturbanceConfig, Disturbances
from sitl_sim.dynamics.ground import GroundModel, HeightMap
from sitl_sim.dynamics.plant import Plant, PlantParams, hover_input
from sitl_sim.errors import ConfigError
from sitl_sim.process.cli import build_parser, make_config

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

RADIUS_M = 0.15
SITL_SIM = Path(sys.executable).with_name("sitl-sim")


def _world() -> VoxelWorld:
    """A 2 m high building (x 2..4) and a bridge deck at z 2..2.5 over x 6..8."""
    building = Box((2.0, 0.0, 0.0), (4.0, 4.0, 2.0))
    bridge = Box((6.0, 0.0, 2.0), (8.0, 4.0, 2.5))
    return VoxelWorld.from_spec(
        WorldSpec((0.0, 0.0, 0.0), (10.0, 4.0, 4.0), 0.5, obstacles=(building, bridge))
    )


# -- ground ------------------------------------------------------------------------------
def test_height_map_is_the_top_below_the_point_never_above() -> None:
    hmap = HeightMap(_world())
    ground = GroundModel(0.0, [(0.5, 0.5, 0.0)], hmap)
    assert ground.height_m(3.0, 1.0, 5.0) == pytest.approx(2.0)  # over the roof
    assert ground.height_m(3.0, 1.0, 2.0) == pytest.approx(2.0)  # resting on it
    assert ground.height_m(3.0, 1.0) == pytest.approx(2.0)  # no height: the column's top
    assert ground.height_m(1.0, 1.0, 5.0) == 0.0  # the street
    assert ground.height_m(7.0, 1.0, 1.0) == 0.0  # under the bridge: the floor
    assert ground.height_m(7.0, 1.0, 3.0) == pytest.approx(2.5)  # on the bridge
    assert ground.height_m(-5.0, 1.0, 5.0) == 0.0  # outside the grid: the floor
    assert ground.height_m(0.6, 0.6, 1.0) == 0.0  # the pad
    assert GroundModel(0.0, [(0.5, 0.5, 0.7)]).height_m(0.6, 0.6, 0.5) == 0.0  # pad above
    assert list(ground.heights_m(np.array([[3.0, 1.0, 5.0], [7.0, 1.0, 1.0]]))) == [2.0, 0.0]


def test_crash_check_agrees_with_the_ground() -> None:
    world = _world()
    ground = GroundModel(0.0, [], HeightMap(world))
    crash = CrashChecker(world, RADIUS_M)

    def touched(p: tuple[float, float, float]) -> bool:
        z = ground.height_m(*p)
        return crash.touched_voxel(np.array(p), z) is not None

    assert not touched((3.0, 1.0, 2.0))  # resting on the roof
    assert not touched((2.1, 1.0, 2.0))  # on the roof near its edge: the body hangs over
    assert touched((1.95, 1.0, 2.0))  # centre over the street, body on the roof edge
    assert touched((1.9, 1.0, 1.0))  # side contact with the wall
    assert not touched((1.8, 1.0, 1.0))
    assert touched((7.0, 1.0, 1.9))  # head against the bridge's underside
    assert not touched((7.0, 1.0, 2.5))  # standing on the bridge


# -- contact -----------------------------------------------------------------------------
def test_contacts_pairs_within_two_radii_with_one_in_the_air() -> None:
    p = np.array([[0.0, 0.0, 1.0], [0.3, 0.0, 1.0], [0.0, 0.31, 1.0], [5.0, 0.0, 0.0]])
    p = np.vstack([p, [[5.1, 0.0, 0.0]]])
    states = np.array([IN_AIR, IN_AIR, IN_AIR, ON_GROUND, ON_GROUND])
    own = np.arange(5)
    assert sorted(contacts(own, p, states, RADIUS_M)) == [(0, 1), (1, 0)]  # 0.3 = 2 r touches
    assert contacts(np.array([0]), p, states, RADIUS_M) == [(0, 1)]
    states[1] = ABSENT  # a wreck takes no part
    assert contacts(own, p, states, RADIUS_M) == []
    states[4] = IN_AIR  # one of two close vehicles flies
    assert sorted(contacts(own, p, states, RADIUS_M)) == [(3, 4), (4, 3)]


def test_board_marks_the_other_workers_vehicle() -> None:
    shared = bytearray(2 * 5 * 8)
    worker_a, worker_b = ContactBoard(shared, 2), ContactBoard(shared, 2)
    worker_b.write(1, np.array([0.0, 0.2, 1.0]), IN_AIR)  # b's last tick: close to a's
    worker_a.write(0, np.array([0.0, 0.0, 1.0]), IN_AIR)
    assert worker_a.resolve(np.array([0]), RADIUS_M) == [(0, 1)]
    worker_b.write(1, np.array([0.0, 3.0, 1.0]), IN_AIR)  # b has moved on since
    assert worker_b.resolve(np.array([1]), RADIUS_M) == [(1, 0)]  # a's mark: b crashes too
    worker_b.write(1, np.array([0.0, 3.0, 1.0]), ABSENT)  # crashed: no second crash
    assert worker_b.resolve(np.array([1]), RADIUS_M) == []


def test_board_measures_other_workers_rows_at_the_readers_time() -> None:
    """Worker b lags 4 ticks (0.2 s): its vehicle, flying at 1.5 m/s towards a's, is where
    its row says 0.2 s ago. At a's time the two touch (0.29 m < 2 r); the stale row alone
    would say 0.59 m apart, and a contact between workers would be missed."""
    shared = bytearray(2 * COLUMNS * 8)
    worker_a, worker_b = ContactBoard(shared, 2), ContactBoard(shared, 2)
    worker_b.write(1, np.array([0.0, 0.59, 1.0, 0.0, -1.5, 0.0]), IN_AIR, t_s=9.8)
    worker_a.write(0, np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]), IN_AIR, t_s=10.0)
    np.testing.assert_allclose(worker_a.positions_m(at_t_s=10.0)[1], [0.0, 0.29, 1.0])
    np.testing.assert_allclose(worker_a.positions_m()[1], [0.0, 0.59, 1.0])  # as written
    assert worker_a.resolve(np.array([0]), RADIUS_M) == []  # without the time: missed
    assert worker_a.resolve(np.array([0]), RADIUS_M, at_t_s=10.0) == [(0, 1)]
    # a stalled worker's row is moved MAX_EXTRAPOLATION_S at most
    worker_b.write(1, np.array([0.0, 5.0, 1.0, 0.0, -1.5, 0.0]), IN_AIR, t_s=0.0)
    assert worker_a.positions_m(at_t_s=10.0)[1][1] == pytest.approx(5.0 - 1.5 * 0.5)


# -- disturbances ------------------------------------------------------------------------
def test_disturbances_off_are_zero() -> None:
    d = Disturbances(DisturbanceConfig(), [1, 2], 0.05)
    for _ in range(10):
        d.step()
    assert not d.has_wind and not DisturbanceConfig().active
    assert np.all(d.wind_mps == 0.0) and np.all(d.position_error_m == 0.0)


def _run(config: DisturbanceConfig, sysids: list[int], ticks: int) -> tuple[np.ndarray, ...]:
    d = Disturbances(config, sysids, 0.05)
    winds, errors = [], []
    for _ in range(ticks):
        d.step()
        winds.append(d.wind_mps.copy())
        errors.append(d.position_error_m.copy())
    return np.array(winds), np.array(errors)


def test_disturbances_reproducible_per_vehicle_with_the_asked_sigma() -> None:
    config = DisturbanceConfig((1.0, -2.0, 0.0), 0.5, 0.3, seed=11)
    winds, errors = _run(config, [1, 2, 3, 4, 5, 6, 7, 8], 12000)
    again_w, again_e = _run(config, [5, 3], 12000)  # another worker split: same streams
    assert np.array_equal(again_w[:, 0], winds[:, 4]) and np.array_equal(
        again_e[:, 1], errors[:, 2]
    )
    other_w, _ = _run(DisturbanceConfig((1.0, -2.0, 0.0), 0.5, 0.3, seed=12), [1], 100)
    assert not np.allclose(other_w[:, 0], winds[:100, 0])
    assert np.mean(winds, axis=(0, 1)) == pytest.approx([1.0, -2.0, 0.0], abs=0.08)
    assert np.std(winds - np.array(config.wind_mps), axis=(0, 1)) == pytest.approx(
        [0.5] * 3, rel=0.1
    )
    assert np.std(errors, axis=(0, 1)) == pytest.approx([0.3] * 3, rel=0.1)
    e = errors[:, :, 0]  # correlated: one tick apart the error barely changes
    lag1 = np.mean(e[1:] * e[:-1]) / np.mean(e * e)
    assert lag1 == pytest.approx(math.exp(-0.05 / GPS_NOISE_TAU_S), abs=0.01)


@pytest.mark.parametrize(
    ("kwargs", "problem"),
    [
        ({"wind_mps": (0.0, 0.0, math.nan)}, "wind"),
        ({"gust_mps": -0.1}, "gust"),
        ({"gps_noise_m": 1e3}, "GPS noise"),
    ],
)
def test_disturbance_config_refuses_bad_values(kwargs: dict[str, object], problem: str) -> None:
    with pytest.raises(ConfigError, match=problem):
        DisturbanceConfig(**kwargs)  # type: ignore[arg-type]


def test_wind_acts_through_the_drag_on_the_air_relative_velocity() -> None:
    plant = Plant(rate_hz=200.0)
    x = np.zeros((2, 8))
    x[:, 2] = 1.0
    x[1, 2] = 0.0  # the second one rests on the ground
    wind = np.array([[2.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    u = hover_input(2)
    u[1, 0] = 0.0
    nxt = plant.step(x, u, np.zeros(2), wind)
    ax = (nxt[0, 3] - x[0, 3]) / plant.dt_s
    assert ax == pytest.approx(PlantParams().drag_x_per_s * 2.0, rel=1e-3)  # A w
    assert np.all(nxt[1, 0:6] == x[1, 0:6])  # a landed vehicle is not blown away
    moving = x.copy()
    moving[0, 3] = 2.0  # flying with the wind: no drag at all
    assert plant.step(moving, u, np.zeros(2), wind)[0, 3] == pytest.approx(2.0)


# -- flags and the [sim] table -----------------------------------------------------------
SIM_MISSION = """
name = "windy"
[world]
bounds_min_m = [-2.0, -2.0, 0.0]
bounds_max_m = [4.0, 4.0, 3.0]
resolution_m = 0.5
[[agents]]
id = "A1"
start_m = [0.0, 0.0, 0.0]
[[goals]]
id = "T1"
position_m = [2.0, 2.0, 1.0]
[sim]
wind_mps = [1.0, 2.0, 0.0]
gust_mps = 0.3
gps_noise_m = 0.2
seed = 9
"""


def test_flags_override_the_mission_sim_table(tmp_path: Path) -> None:
    mission = tmp_path / "windy.toml"
    mission.write_text(SIM_MISSION)
    base = make_config(build_parser().parse_args(["--mission", str(mission)]))
    assert base.disturbances == DisturbanceConfig((1.0, 2.0, 0.0), 0.3, 0.2, 9)
    assert base.seed == 9 and base.faults.seed == 9
    args = ["--mission", str(mission), "--wind-mps", "0,0,-1", "--gps-noise-m", "0"]
    over = make_config(build_parser().parse_args([*args, "--seed", "3"]))
    assert over.disturbances == DisturbanceConfig((0.0, 0.0, -1.0), 0.3, 0.0, 3)
    plain = make_config(build_parser().parse_args(["--vehicles", "2"]))
    assert plain.disturbances == DisturbanceConfig() and plain.seed == 0


@pytest.mark.parametrize(
    ("args", "line"),
    [
        (["--wind-mps", "1,2"], "--wind-mps '1,2': expected three finite numbers VX,VY,VZ"),
        (["--wind-mps", "a,b,c"], "--wind-mps 'a,b,c': expected VX,VY,VZ numbers"),
        (["--wind-mps", "40,0,0"], "--wind-mps: wind must be three components within +-30 m/s"),
        (["--gust-mps", "-1"], "--gust-mps: gust must be in 0..10 m/s, got -1"),
        (["--gps-noise-m", "nan"], "--gps-noise-m: GPS noise must be in 0..50 m, got nan"),
        (["--seed", "-1"], "--seed must be in 0..2**32-1, got -1"),
    ],
)
def test_bad_disturbance_flags_are_one_line_exit_2(args: list[str], line: str) -> None:
    assert SITL_SIM.is_file(), f"console script not installed: {SITL_SIM}"
    r = subprocess.run(
        [str(SITL_SIM), "--vehicles", "1", *args], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [f"sitl-sim: error: {line}"]


def test_a_bad_sim_table_value_names_the_key(tmp_path: Path) -> None:
    mission = tmp_path / "gusty.toml"
    mission.write_text(SIM_MISSION.replace("gust_mps = 0.3", "gust_mps = 30.0"))
    with pytest.raises(ConfigError, match=r"^\[sim\] gust_mps: gust must be in 0..10 m/s"):
        make_config(build_parser().parse_args(["--mission", str(mission)]))
