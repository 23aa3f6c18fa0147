"""`gcs plan` on the paper mission: JSON schema, exports; flyable paths; re-planning."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcs.errors import AssignmentError, PlanningError
from gcs.mission.spec import load_mission
from gcs.planning.costmodel import cell_costs
from gcs.planning.octomap_io import read_bt_grid
from gcs.planning.plan import plan_mission
from gcs.planning.world import VoxelWorld

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "missions" / "paper_4uav.toml"


def gcs_cmd() -> list[str]:
    script = Path(sys.executable).parent / "gcs"
    return [str(script)] if script.exists() else [sys.executable, "-m", "gcs"]


@pytest.fixture(scope="module")
def plan_json(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], Path]:
    d = tmp_path_factory.mktemp("plan")
    out = subprocess.run(
        [
            *gcs_cmd(),
            "plan",
            str(PAPER),
            "--json",
            "--export-grid",
            str(d / "g.npz"),
            "--export-octomap",
            str(d / "g.bt"),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout), d


def test_json_schema(plan_json: tuple[dict[str, Any], Path]) -> None:
    data, _ = plan_json
    for key in (
        "agents",
        "goals",
        "cost_matrix",
        "cost_exact",
        "assignment",
        "unassigned_agents",
        "unserved_goals",
        "total_cost",
        "paths",
        "timings_s",
    ):
        assert key in data, key
    assert data["agents"] == ["A1", "A2", "A3", "A4"] and data["goals"] == ["T1", "T2", "T3", "T4"]
    assert len(data["cost_matrix"]) == 4 and all(len(r) == 4 for r in data["cost_matrix"])
    assert all(isinstance(v, float) for r in data["cost_matrix"] for v in r)
    assert all(all(r) for r in data["cost_exact"])  # 16 pairs: full matrix by default
    pairs = {(a["agent"], a["goal"]) for a in data["assignment"]}
    assert pairs == {("A1", "T2"), ("A2", "T1"), ("A3", "T3"), ("A4", "T4")}  # as Table II
    assert data["total_cost"] == pytest.approx(sum(a["cost"] for a in data["assignment"]))
    assert data["unassigned_agents"] == [] and data["unserved_goals"] == []
    for stage in ("world", "costs", "matrix", "assignment", "paths"):
        assert data["timings_s"][stage] >= 0.0
    mission = load_mission(PAPER)
    world = VoxelWorld.from_spec(mission.world)
    for agent in mission.agents:
        p = data["paths"][agent.id]
        goal = next(g for g in mission.goals if g.id == p["goal"])
        assert p["voxels"][0] == list(world.voxel_of(agent.start_m))
        assert p["voxels"][-1] == list(world.voxel_of(goal.position_m))
        assert p["waypoints_m"][0] == pytest.approx(
            world.voxel_center(world.voxel_of(agent.start_m))
        )
        assert p["waypoints_m"][-1] == pytest.approx(
            world.voxel_center(world.voxel_of(goal.position_m))
        )
        assert 2 <= len(p["waypoints_m"]) <= len(p["voxels"])
        assert p["length_m"] > 0.0 and p["min_clearance_m"] > 0.0


def test_exports(plan_json: tuple[dict[str, Any], Path]) -> None:
    _, d = plan_json
    mission = load_mission(PAPER)
    world = VoxelWorld.from_spec(mission.world)
    with np.load(d / "g.npz") as g:
        np.testing.assert_array_equal(g["occupancy"], world.occupancy)
        np.testing.assert_array_equal(g["cell_cost"], cell_costs(world.occupancy, mission.planner))
        c = g["cell_cost"]
        # hand-computed along x at y = 6.6 m, z = 0.6 m: west wall voxel, then its risk cube
        assert np.isinf(c[0, 40, 6])  # wall voxel (centre x = -9.4): impassable
        assert c[1, 40, 6] == 3334.0  # free, d^2 = 1: floor(10000 / 3) + 1
        assert c[2, 40, 6] == 1667.0  # free, d^2 = 4: floor(10000 / 6) + 1
        assert c[3, 40, 6] == 1.0  # Chebyshev distance 3 > r = 2: plain free voxel
        assert tuple(g["origin_m"]) == mission.world.bounds_min_m
        assert float(g["resolution_m"]) == 0.4
    back = read_bt_grid(d / "g.bt", world.origin_m, world.resolution_m, world.shape)
    np.testing.assert_array_equal(back, world.occupancy)


def test_tables_and_lazy_mode() -> None:
    out = subprocess.run(
        [*gcs_cmd(), "plan", str(PAPER)], capture_output=True, text=True, check=True
    ).stdout
    assert "cost matrix: full" in out and "total cost:" in out and "timings:" in out
    lazy = subprocess.run(
        [*gcs_cmd(), "plan", str(PAPER), "--lazy", "--json"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    data = json.loads(lazy)
    full = plan_mission(load_mission(PAPER))
    assert data["total_cost"] == pytest.approx(full.assignment.total_cost)
    exact = np.array(data["cost_exact"])
    assert not exact.all()
    for a in data["assignment"]:
        assert exact[data["agents"].index(a["agent"]), data["goals"].index(a["goal"])]


def test_waypoints_keep_the_raw_paths_clearance_and_avoid_new_risk() -> None:
    mission = load_mission(PAPER)
    world = VoxelWorld.from_spec(mission.world)
    cost = cell_costs(world.occupancy, mission.planner)
    clearance = world.clearance_m()
    result = plan_mission(mission, world=world)
    origin = np.asarray(world.origin_m)
    for p in result.paths.values():
        raw = {tuple(v) for v in p.voxels}
        wps = np.asarray(p.waypoints_m)
        for a, b in itertools.pairwise(wps):
            t = np.linspace(0.0, 1.0, 400)[:, None]
            vox = np.floor((a + t * (b - a) - origin) / world.resolution_m).astype(int)
            for v in map(tuple, vox):
                assert clearance[v] >= p.min_clearance_m - 1e-6
                assert cost[v] == 1.0 or v in raw


def test_replan_from_current_positions_for_a_subset() -> None:
    mission = load_mission(PAPER)
    r = plan_mission(
        mission, starts_m={"A3": (-4.0, -6.0, -1.0)}, agent_ids=["A3", "A4"], goal_ids=["T1", "T4"]
    )
    assert r.agents == ("A3", "A4") and r.goals == ("T1", "T4")
    assert r.goal_of("A3") == "T1" and r.goal_of("A4") == "T4"
    with pytest.raises(PlanningError, match="unknown agent"):
        plan_mission(mission, agent_ids=["A9"])
    with pytest.raises(PlanningError, match="A1"):
        plan_mission(mission, starts_m={"A1": (0.0, 0.0, -1.5)})  # inside the floor cube
    with pytest.raises(PlanningError, match="outside"):
        plan_mission(mission, starts_m={"A1": (0.0, 0.0, 9.0)})


def test_unservable_goal_and_partial_plans(tmp_path: Path) -> None:
    text = PAPER.read_text().replace(
        '[[goals]]\nid = "T4"',
        '[[world.obstacles]]\nkind = "box"\n'
        "min_m = [7.0, 7.0, -2.0]\nmax_m = [9.6, 7.4, 2.8]\n"
        '[[world.obstacles]]\nkind = "box"\n'
        "min_m = [7.0, 7.0, -2.0]\nmax_m = [7.4, 9.6, 2.8]\n"
        '[[goals]]\nid = "T4"',
    )
    path = tmp_path / "walled.toml"
    path.write_text(text)
    mission = load_mission(path)  # T4 sits in a corner walled off from the room
    with pytest.raises(AssignmentError, match="T4 cannot be reached"):
        plan_mission(mission)
    r = plan_mission(mission, allow_partial=True)
    assert r.assignment.unserved_goals == (3,) and len(r.paths) == 3
    assert np.isinf(r.cost_matrix[:, 3]).all()
    out = subprocess.run([*gcs_cmd(), "plan", str(path)], capture_output=True, text=True)
    assert (
        out.returncode == 2
        and "T4 cannot be reached" in out.stderr
        and "Traceback" not in out.stderr
    )


def test_city_mission_lazy_equals_full() -> None:
    mission = load_mission(ROOT / "missions" / "city_16uav.toml")
    assert len(mission.agents) == 16 and len(mission.goals) == 16
    world = VoxelWorld.from_spec(mission.world)
    assert 0.16 <= float(np.mean(world.occupancy == 1)) <= 0.24
    full = plan_mission(mission, world=world)
    lazy = plan_mission(mission, world=world, full_matrix=False)
    assert lazy.assignment.total_cost == pytest.approx(full.assignment.total_cost, rel=1e-12)
    assert int(lazy.cost_exact.sum()) < 256
    assert all(lazy.cost_exact[i, j] for i, j in lazy.assignment.pairs)


def test_bottleneck_objective_from_the_mission_file(tmp_path: Path) -> None:
    path = tmp_path / "b.toml"
    path.write_text(PAPER.read_text().replace('objective = "sum"', 'objective = "bottleneck"'))
    b = plan_mission(load_mission(path))
    s = plan_mission(load_mission(PAPER))
    assert b.assignment.max_cost <= s.assignment.max_cost + 1e-9
    c = s.cost_matrix
    perms = list(itertools.permutations(range(4)))
    best_max = min(max(c[i, p[i]] for i in range(4)) for p in perms)
    best_sum = min(
        sum(c[i, p[i]] for i in range(4))
        for p in perms
        if max(c[i, p[i]] for i in range(4)) == best_max
    )
    assert b.assignment.max_cost == pytest.approx(best_max)
    assert b.assignment.total_cost == pytest.approx(best_sum)


def test_json_is_strict_without_obstacles(tmp_path: Path) -> None:
    path = tmp_path / "empty.toml"
    path.write_text(
        "[world]\nbounds_min_m = [0.0, 0.0, 0.0]\nbounds_max_m = [4.0, 4.0, 2.0]\n"
        'resolution_m = 0.4\n[[agents]]\nid = "A1"\nstart_m = [0.2, 0.2, 0.2]\n'
        '[[goals]]\nid = "T1"\nposition_m = [3.8, 3.8, 1.0]\n'
    )
    out = subprocess.run(
        [*gcs_cmd(), "plan", str(path), "--json"], capture_output=True, text=True, check=True
    )

    def no_constants(name: str) -> None:
        raise ValueError(f"non-standard JSON constant {name}")

    data = json.loads(out.stdout, parse_constant=no_constants)
    p = data["paths"]["A1"]
    assert p["min_clearance_m"] is None  # no obstacle anywhere
    assert p["waypoints_m"] == [pytest.approx([0.2, 0.2, 0.2]), pytest.approx([3.8, 3.8, 1.0])]
    # voxel (0, 0, 0) to (9, 9, 2) in free space: 2 x (2 sqrt(3) + 7 sqrt(2))
    assert data["total_cost"] == pytest.approx(2 * (2 * 3**0.5 + 7 * 2**0.5), rel=1e-12)


@pytest.mark.parametrize(
    ("flag", "value", "words"),
    [
        ("--export-grid", "missing/dir/g.npz", "does not exist"),
        ("--export-grid", "g.txt", "must end in .npz"),
        ("--export-grid", ".", "must end in .npz"),
        ("--export-octomap", "missing/m.bt", "does not exist"),
    ],
)
def test_unwritable_export_paths_exit_2_before_planning(
    tmp_path: Path, flag: str, value: str, words: str
) -> None:
    r = subprocess.run(
        [*gcs_cmd(), "plan", str(PAPER), flag, value],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert r.returncode == 2
    assert words in r.stderr and flag in r.stderr
    assert "Traceback" not in r.stderr
    assert list(tmp_path.iterdir()) == []
