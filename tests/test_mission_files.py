"""Every validation error of a mission file, through load_mission / plan_mission and `gcs plan`."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gcs.errors import MissionError
from gcs.mission.parse import MAX_VOXELS, max_voxels
from gcs.mission.spec import load_mission
from gcs.planning.octomap_io import write_bt_grid
from gcs.planning.plan import plan_mission

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

BASE = """\
[world]
bounds_min_m = [0.0, 0.0, 0.0]
bounds_max_m = [4.0, 4.0, 2.0]
resolution_m = 0.4
[[world.obstacles]]
kind = "box"
min_m = [1.6, 1.6, 0.0]
max_m = [2.4, 2.4, 2.0]
[[agents]]
id = "A1"
start_m = [0.2, 0.2, 0.2]
[[agents]]
id = "A2"
start_m = [3.8, 0.2, 0.2]
[[goals]]
id = "T1"
position_m = [3.8, 3.8, 1.0]
"""

# (name, text replaced, replacement, field named, words of the problem)
CASES = [
    ("unknown top key", "[world]\n", 'colour = "red"\n[world]\n', "colour", ["unknown key"]),
    (
        "unknown world key",
        "resolution_m = 0.4\n",
        "resolution_m = 0.4\nfoo = 1\n",
        "world.foo",
        ["unknown key"],
    ),
    (
        "unknown agent key",
        'id = "A1"\n',
        'id = "A1"\nspeed = 2\n',
        "agents[0].speed",
        ["unknown key"],
    ),
    (
        "unknown obstacle key",
        'kind = "box"\n',
        'kind = "box"\ncolour = 1\n',
        "world.obstacles[0].colour",
        ["unknown key"],
    ),
    ("wrong type", "resolution_m = 0.4", 'resolution_m = "fine"', "world.resolution_m", ["number"]),
    (
        "wrong element type",
        "[0.2, 0.2, 0.2]",
        '[0.2, "x", 0.2]',
        "agents[0].start_m[1]",
        ["number"],
    ),
    ("wrong length", "[0.2, 0.2, 0.2]", "[0.2, 0.2]", "agents[0].start_m", ["3 numbers", "got 2"]),
    ("not a list", "[3.8, 3.8, 1.0]", "3.8", "goals[0].position_m", ["list of 3"]),
    ("bad kind", 'kind = "box"', 'kind = "sphere"', "world.obstacles[0].kind", ["sphere"]),
    (
        "inverted bounds",
        "bounds_max_m = [4.0, 4.0, 2.0]",
        "bounds_max_m = [4.0, -1.0, 2.0]",
        "world.bounds_max_m[1]",
        ["greater than"],
    ),
    ("zero resolution", "resolution_m = 0.4", "resolution_m = 0.0", "world.resolution_m", ["> 0"]),
    (
        "negative resolution",
        "resolution_m = 0.4",
        "resolution_m = -0.4",
        "world.resolution_m",
        ["> 0"],
    ),
    ("duplicate agent id", 'id = "A2"', 'id = "A1"', "agents[1].id", ["duplicate", "A1"]),
    (
        "start outside bounds",
        "[3.8, 0.2, 0.2]",
        "[4.2, 0.2, 0.2]",
        "agents[1].start_m",
        ["A2", "outside", "voxel [10, 0, 0]"],
    ),
    (
        "goal inside obstacle",
        "[3.8, 3.8, 1.0]",
        "[2.0, 2.0, 1.0]",
        "goals[0].position_m",
        ["T1", "obstacle", "voxel [5, 5, 2]"],
    ),
    (
        "missing map file",
        "resolution_m = 0.4\n",
        'resolution_m = 0.4\nmap = "nope.bt"\n',
        "world.map",
        ["does not exist"],
    ),
    (
        "not an octomap",
        "resolution_m = 0.4\n",
        'resolution_m = 0.4\nmap = "fake.bt"\n',
        "world.map",
        ["not an OctoMap"],
    ),
    (
        "unknown cheaper than free",
        "[world]\n",
        "[planner]\nunknown_cost = 0.5\n[world]\n",
        "planner.unknown_cost",
        [">= 1", "0.5"],
    ),
    (
        "risk radius too large",
        "[world]\n",
        "[planner]\nrisk_radius_vox = 100000\n[world]\n",
        "planner.risk_radius_vox",
        ["0..32"],
    ),
    (
        "grid too large",
        "resolution_m = 0.4",
        "resolution_m = 0.0001",
        "world.resolution_m",
        ["voxels", "more than"],
    ),
    (
        "start and goal share a voxel",
        "[3.8, 3.8, 1.0]",
        "[0.3, 0.3, 0.3]",
        "goals[0].position_m",
        ["T1", "same voxel [0, 0, 0]", "A1"],
    ),
    (
        "origin at the pole",
        "resolution_m = 0.4",
        "resolution_m = 0.4\norigin_lla = [90.0, 0.0, 0.0]",
        "world.origin_lla",
        ["pole"],
    ),
    ("traversing id", 'id = "A1"', 'id = "../../../../tmp/x"', "agents[0].id", ["not a valid id"]),
    ("id with a newline", 'id = "T1"', 'id = "T1\\nWARNING"', "goals[0].id", ["not a valid id"]),
    ("id with an escape", 'id = "A2"', 'id = "\\u001b[2J"', "agents[1].id", ["not a valid id"]),
    ("too long id", 'id = "A2"', f'id = "{"A" * 100_000}"', "agents[1].id", ["not a valid id"]),
    (
        "bad at_goal",
        "[[agents]]",
        '[flight]\nat_goal = "orbit"\n[[agents]]',
        "flight.at_goal",
        ["land"],
    ),
    (
        "bad separation",
        "[[agents]]",
        "[flight]\nseparation_m = 0\n[[agents]]",
        "flight.separation_m",
        ["> 0"],
    ),
    ("unknown sim key", "[[agents]]", "[sim]\nrain = 1\n[[agents]]", "sim.rain", ["unknown key"]),
    (
        "bad wind",
        "[[agents]]",
        "[sim]\nwind_mps = [1, 2]\n[[agents]]",
        "sim.wind_mps",
        ["3 numbers"],
    ),
    ("negative gust", "[[agents]]", "[sim]\ngust_mps = -1\n[[agents]]", "sim.gust_mps", [">= 0"]),
    ("bad seed", "[[agents]]", "[sim]\nseed = 1.5\n[[agents]]", "sim.seed", ["integer"]),
    (
        "bad avoidance",
        "[[agents]]",
        "[sim]\navoidance = 1\n[[agents]]",
        "sim.avoidance",
        ["true or false"],
    ),
]


def write_case(tmp_path: Path, old: str, new: str) -> Path:
    assert old in BASE
    (tmp_path / "fake.bt").write_text("this is not an octree\n")
    path = tmp_path / "mission.toml"
    path.write_text(BASE.replace(old, new, 1))
    return path


def gcs_cmd() -> list[str]:
    script = Path(sys.executable).parent / "gcs"
    return [str(script)] if script.exists() else [sys.executable, "-m", "gcs"]


def test_base_mission_is_valid(tmp_path: Path) -> None:
    path = tmp_path / "ok.toml"
    path.write_text(BASE)
    m = load_mission(path)
    assert [a.id for a in m.agents] == ["A1", "A2"]
    assert len(plan_mission(m).paths) == 1  # 2 agents, 1 goal: one surplus agent


def test_sim_and_flight_safety_fields_are_read(tmp_path: Path) -> None:
    text = BASE.replace(
        "[[agents]]",
        '[flight]\nseparation_m = 1.5\nat_goal = "hover"\n'
        "[sim]\nwind_mps = [1.0, -0.5, 0.0]\ngust_mps = 0.3\ngps_noise_m = 0.05\nseed = 7\n"
        "avoidance = true\n"
        "[[agents]]",
        1,
    )
    path = tmp_path / "mission.toml"
    path.write_text(text)
    m = load_mission(path)
    assert (m.flight.separation_m, m.flight.at_goal) == (1.5, "hover")
    assert m.sim.wind_mps == (1.0, -0.5, 0.0)
    assert (m.sim.gust_mps, m.sim.gps_noise_m, m.sim.seed, m.sim.avoidance) == (0.3, 0.05, 7, True)
    d = load_mission(_base(tmp_path))
    assert not d.sim.avoidance
    assert (d.flight.separation_m, d.flight.at_goal, d.sim.gust_mps) == (1.0, "land", 0.0)


def _base(tmp_path: Path) -> Path:
    path = tmp_path / "base.toml"
    path.write_text(BASE)
    return path


@pytest.mark.parametrize(("name", "old", "new", "fld", "words"), CASES, ids=[c[0] for c in CASES])
def test_validation_error_names_file_field_and_problem(
    tmp_path: Path, name: str, old: str, new: str, fld: str, words: list[str]
) -> None:
    path = write_case(tmp_path, old, new)
    with pytest.raises(MissionError) as info:
        load_mission(path)
    assert info.value.path == str(path)
    assert info.value.field == fld
    for w in words:
        assert w in info.value.problem


@pytest.mark.parametrize(
    ("name", "old", "new", "fld", "words"),
    [
        c
        for c in CASES
        if c[0] in ("unknown world key", "wrong length", "goal inside obstacle", "not an octomap")
    ],
)
def test_gcs_plan_on_a_bad_file_exits_2_without_traceback(
    tmp_path: Path, name: str, old: str, new: str, fld: str, words: list[str]
) -> None:
    path = write_case(tmp_path, old, new)
    out = subprocess.run([*gcs_cmd(), "plan", str(path)], capture_output=True, text=True)
    assert out.returncode == 2
    assert str(path) in out.stderr and fld in out.stderr
    assert "Traceback" not in out.stderr and out.stdout == ""


def test_missing_mission_file_exits_2(tmp_path: Path) -> None:
    out = subprocess.run(
        [*gcs_cmd(), "plan", str(tmp_path / "no.toml")], capture_output=True, text=True
    )
    assert out.returncode == 2 and "no such file" in out.stderr and "Traceback" not in out.stderr


def test_the_voxel_cap_follows_this_machines_memory(tmp_path: Path) -> None:
    cap = max_voxels()
    assert cap <= MAX_VOXELS
    side_vox = math.ceil((1.05 * cap / 250) ** 0.5)  # just over the cap, 250 voxels high
    path = write_case(
        tmp_path,
        "bounds_max_m = [4.0, 4.0, 2.0]",
        f"bounds_max_m = [{side_vox * 0.4:.1f}, {side_vox * 0.4:.1f}, 100.0]",
    )
    with pytest.raises(MissionError) as err:
        load_mission(path)
    assert err.value.field == "world.resolution_m"
    assert f"{cap:.3g}" in str(err.value)


def test_a_map_that_is_a_directory_is_not_a_regular_file(tmp_path: Path) -> None:
    (tmp_path / "maps.bt").mkdir()
    path = write_case(tmp_path, "resolution_m = 0.4", 'resolution_m = 0.4\nmap = "maps.bt"')
    with pytest.raises(MissionError) as err:
        load_mission(path)
    assert err.value.field == "world.map"
    assert "not a regular file" in str(err.value)


def test_a_directory_named_like_a_mission_exits_2(tmp_path: Path) -> None:
    folder = tmp_path / "dir.toml"
    folder.mkdir()
    out = subprocess.run([*gcs_cmd(), "plan", str(folder)], capture_output=True, text=True)
    assert out.returncode == 2 and "is a directory" in out.stderr
    assert str(folder) in out.stderr and "Traceback" not in out.stderr


def test_start_inside_an_occupied_voxel_of_the_octomap(tmp_path: Path) -> None:
    """Only the planner knows the .bt map's occupancy: it names the field and the voxel."""
    grid = np.zeros((10, 10, 5), dtype=np.int8)
    grid[9, 0, 0] = 1  # where A2 starts
    write_bt_grid(tmp_path / "room.bt", grid, (0.0, 0.0, 0.0), 0.4)
    path = write_case(tmp_path, "resolution_m = 0.4\n", 'resolution_m = 0.4\nmap = "room.bt"\n')
    mission = load_mission(path)
    with pytest.raises(MissionError) as info:
        plan_mission(mission)
    assert info.value.field == "agents[1].start_m"
    assert "A2" in info.value.problem and "voxel [9, 0, 0]" in info.value.problem
    out = subprocess.run([*gcs_cmd(), "plan", str(path)], capture_output=True, text=True)
    assert (
        out.returncode == 2 and "agents[1].start_m" in out.stderr and "Traceback" not in out.stderr
    )


def test_a_usage_error_is_one_line_pointing_to_help() -> None:
    out = subprocess.run(
        [*gcs_cmd(), "plan", "--no-such-option", "x.toml"], capture_output=True, text=True
    )
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert lines == ["gcs: error: unrecognized arguments: --no-such-option (see gcs --help)"]
