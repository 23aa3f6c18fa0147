"""Routes missions: the new mission fields (validated, backwards compatible), D*+ costs
between all points, `gcs plan` of a routes mission, and the one-goal-per-agent case giving
the Hungarian method's answer."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gcs.errors import MissionError
from gcs.mission.spec import (
    DEFAULT_ROUTE_TIME_LIMIT_S,
    ROUTE_TIME_MAX_S,
    default_route_time_limit_s,
    load_mission,
)
from gcs.planning.costmatrix import full_matrix
from gcs.planning.costmodel import cell_costs
from gcs.planning.plan import plan_mission
from gcs.planning.world import VoxelWorld
from gcs.routing.costs import point_costs
from gcs.routing.mission_plan import plan_routes

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "missions" / "paper_4uav.toml"
INSPECTION = ROOT / "missions" / "inspection_4uav.toml"

BASE = """\
[world]
bounds_min_m = [0.0, 0.0, 0.0]
bounds_max_m = [4.0, 4.0, 2.0]
resolution_m = 0.4
[planner]
assignment = "routes"
[[agents]]
id = "A1"
start_m = [0.2, 0.2, 0.2]
capabilities = ["camera"]
[[goals]]
id = "T1"
position_m = [3.8, 3.8, 1.0]
[[goals]]
id = "T2"
position_m = [3.8, 0.2, 1.0]
"""

# (name, text replaced, replacement, field named, words of the problem)
CASES = [
    (
        "assignment",
        'assignment = "routes"',
        'assignment = "tsp"',
        "planner.assignment",
        ["one-to-one"],
    ),
    (
        "route objective",
        'assignment = "routes"',
        'assignment = "routes"\nobjective = "bottleneck"',
        "planner.objective",
        ["makespan"],
    ),
    (
        "time limit",
        'assignment = "routes"',
        'assignment = "routes"\ntime_limit_s = 0',
        "planner.time_limit_s",
        ["> 0"],
    ),
    (
        "time limit huge",
        'assignment = "routes"',
        'assignment = "routes"\ntime_limit_s = 1e6',
        "planner.time_limit_s",
        ["<="],
    ),
    (
        "one-to-one time limit",
        'assignment = "routes"',
        "time_limit_s = 2",
        "planner.time_limit_s",
        ["routes"],
    ),
    (
        "one-to-one goal field",
        'assignment = "routes"',
        'assignment = "one-to-one"',
        "agents[0].capabilities",
        ["routes"],
    ),
    (
        "capabilities type",
        'capabilities = ["camera"]',
        'capabilities = "camera"',
        "agents[0].capabilities",
        ["list"],
    ),
    (
        "capability name",
        'capabilities = ["camera"]',
        'capabilities = ["a b"]',
        "agents[0].capabilities[0]",
        ["valid id"],
    ),
    (
        "capability twice",
        'capabilities = ["camera"]',
        'capabilities = ["camera", "camera"]',
        "agents[0].capabilities[1]",
        ["twice"],
    ),
    (
        "speed",
        'capabilities = ["camera"]',
        "cruise_speed_mps = 0",
        "agents[0].cruise_speed_mps",
        ["> 0"],
    ),
    (
        "endurance",
        'capabilities = ["camera"]',
        "endurance_s = -5",
        "agents[0].endurance_s",
        ["> 0"],
    ),
    (
        "agent payload",
        'capabilities = ["camera"]',
        "payload_kg = -1",
        "agents[0].payload_kg",
        [">= 0"],
    ),
    (
        "return",
        'capabilities = ["camera"]',
        'return = "home"',
        "agents[0].return",
        ["start", "stay"],
    ),
    ("service", 'id = "T1"', 'id = "T1"\nservice_s = -1', "goals[0].service_s", [">= 0"]),
    (
        "service type",
        'id = "T1"',
        'id = "T1"\nservice_s = "long"',
        "goals[0].service_s",
        ["number"],
    ),
    ("goal payload", 'id = "T2"', 'id = "T2"\npayload_kg = -0.5', "goals[1].payload_kg", [">= 0"]),
    (
        "window",
        'id = "T1"',
        'id = "T1"\nearliest_s = 50\nlatest_s = 10',
        "goals[0].latest_s",
        ["before earliest_s"],
    ),
    (
        "requires typo",
        'id = "T2"',
        'id = "T2"\nrequires = ["camrea"]',
        "goals[1].requires[0]",
        ["no agent", "camera"],
    ),
    (
        "battery reserve",
        'assignment = "routes"',
        'assignment = "routes"\n[flight]\nbattery_reserve = 1.0',
        "flight.battery_reserve",
        ["fraction in [0, 1)"],
    ),
    (
        "unknown goal key",
        'id = "T2"',
        'id = "T2"\nduration_s = 3',
        "goals[1].duration_s",
        ["unknown key"],
    ),
]


@pytest.mark.parametrize(("name", "old", "new", "fld", "words"), CASES, ids=[c[0] for c in CASES])
def test_every_routing_field_is_validated(
    tmp_path: Path, name: str, old: str, new: str, fld: str, words: list[str]
) -> None:
    path = tmp_path / "m.toml"
    assert old in BASE
    path.write_text(BASE.replace(old, new, 1))
    with pytest.raises(MissionError) as exc:
        load_mission(path)
    assert exc.value.field == fld
    assert exc.value.path == str(path)
    for w in words:
        assert w in exc.value.problem


def test_a_bad_field_exits_2_naming_file_and_field(tmp_path: Path) -> None:
    path = tmp_path / "m.toml"
    path.write_text(BASE.replace('id = "T1"', 'id = "T1"\nservice_s = -1'))
    out = subprocess.run(
        [sys.executable, "-m", "gcs", "plan", str(path)], capture_output=True, text=True
    )
    assert out.returncode == 2
    assert str(path) in out.stderr and "goals[0].service_s" in out.stderr


def test_existing_missions_keep_their_meaning() -> None:
    m = load_mission(PAPER)
    assert m.planner.assignment == "one-to-one"
    assert all(a.capabilities == () and math.isinf(a.endurance_s) for a in m.agents)
    assert all(g.service_s == 0.0 and math.isinf(g.latest_s) for g in m.goals)


def test_routes_fields_are_read(tmp_path: Path) -> None:
    path = tmp_path / "m.toml"
    text = BASE.replace('id = "T1"', 'id = "T1"\nservice_s = 4\nearliest_s = 2\nlatest_s = 90')
    text = text.replace('assignment = "routes"', 'assignment = "routes"\nobjective = "makespan"')
    path.write_text(text + 'requires = ["camera"]\npayload_kg = 0.2\n')
    m = load_mission(path)
    assert m.planner.route_objective == "makespan"
    assert (m.goals[0].service_s, m.goals[0].earliest_s, m.goals[0].latest_s) == (4, 2, 90)
    assert m.goals[1].requires == ("camera",) and m.goals[1].payload_kg == 0.2
    assert m.agents[0].capabilities == ("camera",) and m.agents[0].return_to == "start"


def test_point_costs_are_the_planners_costs() -> None:
    """The all-points costs hold the one-to-one cost matrix, and are symmetric."""
    m = load_mission(PAPER)
    world = VoxelWorld.from_spec(m.world)
    cost = cell_costs(world.occupancy, m.planner)
    starts = np.array([world.voxel_of(a.start_m) for a in m.agents])
    goals = np.array([world.voxel_of(g.position_m) for g in m.goals])
    pc = point_costs(cost, starts, goals, world.resolution_m)
    table1 = full_matrix(cost, starts, goals).costs * world.resolution_m
    n = len(starts)
    np.testing.assert_allclose(pc.cost_m[:n, n:], table1, rtol=1e-9)
    sub = pc.cost_m[n:, :]
    np.testing.assert_allclose(sub, pc.cost_m[:, n:].T, rtol=1e-9)
    assert pc.searches == len(goals)


@pytest.mark.parametrize("nearest", [2, 6])
def test_nearest_mode_is_exact_nearby_and_an_upper_bound_elsewhere(nearest: int) -> None:
    """Few searches, each to its nearest goals: exact where searched, never below elsewhere."""
    m = load_mission(INSPECTION)
    world = VoxelWorld.from_spec(m.world)
    cost = cell_costs(world.occupancy, m.planner)
    starts = np.array([world.voxel_of(a.start_m) for a in m.agents])
    goals = np.array([world.voxel_of(g.position_m) for g in m.goals])
    full = point_costs(cost, starts, goals, world.resolution_m)
    near = point_costs(cost, starts, goals, world.resolution_m, nearest=nearest)
    n = len(starts)
    used = np.ones(full.cost_m.shape, dtype=bool)
    used[:n, :n] = False
    assert np.isfinite(near.cost_m[used]).all()  # every pair a route may fly has a cost
    both = near.exact & used
    np.testing.assert_allclose(near.cost_m[both], full.cost_m[both], rtol=1e-9)
    assert (near.cost_m[used] >= full.cost_m[used] - 1e-9).all()
    assert (~near.exact[used]).any()  # some entries are bounds, not searched
    assert near.expanded < full.expanded


def test_one_goal_per_agent_gives_table_ii(tmp_path: Path) -> None:
    """The paper mission as routes, one goal per agent (capacity): the Hungarian answer."""
    text = PAPER.read_text()
    text = text.replace("[planner]\n", '[planner]\nassignment = "routes"\ntime_limit_s = 0.5\n', 1)
    text = text.replace("start_m = [", 'payload_kg = 1.0\nreturn = "stay"\nstart_m = [')
    text = text.replace("position_m = [", "payload_kg = 1.0\nposition_m = [")
    path = tmp_path / "paper_routes.toml"
    path.write_text(text)
    routes = plan_routes(load_mission(path))
    paper = plan_mission(load_mission(PAPER), deconflict=False)
    by_routes = {routes.agents[r.vehicle]: routes.goals[r.goals[0]] for r in routes.solution.routes}
    by_hungarian = {paper.agents[i]: paper.goals[j] for i, j in paper.assignment.pairs}
    assert by_routes == by_hungarian
    res = load_mission(PAPER).world.resolution_m
    flown_m = sum(leg.cost_m for legs in routes.legs.values() for leg in legs)
    assert flown_m == pytest.approx(paper.assignment.total_cost * res, rel=1e-9)  # Table II


@pytest.fixture(scope="module")
def inspection_json(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    path = tmp_path_factory.mktemp("insp") / "inspection.toml"
    text = INSPECTION.read_text().replace("time_limit_s = 3.0", "time_limit_s = 1.0")
    path.write_text(text.replace("# 4 vehicles", "# (copy) 4 vehicles"))
    out = subprocess.run(
        [sys.executable, "-m", "gcs", "plan", str(path), "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout)  # type: ignore[no-any-return]


def test_inspection_plan_serves_every_point_within_its_limits(
    inspection_json: dict[str, object],
) -> None:
    plan = inspection_json
    m = load_mission(INSPECTION)
    agents = {a.id: a for a in m.agents}
    goals = {g.id: g for g in m.goals}
    routes = plan["routes"]
    assert isinstance(routes, dict)
    assert plan["unserved"] == {}
    served = [s["goal"] for r in routes.values() for s in r["stops"]]
    assert sorted(served) == sorted(goals)
    for aid, r in routes.items():
        a = agents[aid]
        assert r["duration_s"] <= a.endurance_s + 1e-6
        assert sum(goals[s["goal"]].payload_kg for s in r["stops"]) <= a.payload_kg + 1e-9
        for s in r["stops"]:
            g = goals[s["goal"]]
            assert set(g.requires) <= set(a.capabilities)
            assert g.earliest_s - 1e-6 <= s["start_s"] <= g.latest_s + 1e-6
            assert s["served_s"] == pytest.approx(s["start_s"] + g.service_s)
        # a leg per stop, and one back for "start"; waypoints end at the goal
        assert len(r["legs"]) == len(r["stops"]) + (a.return_to == "start" and bool(r["stops"]))
        for leg, s in zip(r["legs"], r["stops"], strict=False):
            assert leg["to"] == s["goal"]
            end = np.array(leg["waypoints_m"][-1])
            assert np.linalg.norm(end - np.array(goals[s["goal"]].position_m)) < 1e-6


def test_gcs_plan_prints_each_route_with_times() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "gcs", "plan", str(INSPECTION)],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "Routes" in out.stdout
    assert "served 40 of 40 goals" in out.stdout
    assert "deconfliction: predicted least separation" in out.stdout  # the routes in time
    for aid in ("A1", "A2", "A3", "A4"):
        assert aid in out.stdout
    assert "routing:" in out.stderr


def test_route_figure_is_drawn(tmp_path: Path) -> None:
    from gcs.report.route_plot import plot_routes

    path = tmp_path / "m.toml"
    path.write_text(
        BASE.replace('assignment = "routes"', 'assignment = "routes"\ntime_limit_s = 0.2')
    )
    mission = load_mission(path)
    world = VoxelWorld.from_spec(mission.world)
    out = plot_routes(tmp_path / "routes.png", mission, world, plan_routes(mission, world=world))
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_default_time_limit_grows_with_the_goals(tmp_path: Path) -> None:
    def mission(n_goals: int, extra: str = "") -> Path:
        goals = "".join(
            f'[[goals]]\nid = "G{i}"\nposition_m = [{0.2 + 0.4 * (i % 10):.1f}, '
            f"{0.6 + 0.4 * (i // 10 % 8):.1f}, {0.2 + 0.4 * (i // 80):.1f}]\n"
            for i in range(n_goals)
        )
        path = tmp_path / f"m{n_goals}{len(extra)}.toml"
        head = BASE.split("[[goals]]")[0].replace(
            "bounds_max_m = [4.0, 4.0, 2.0]", "bounds_max_m = [4.0, 4.0, 3.2]"
        )
        path.write_text(
            head.replace('assignment = "routes"', 'assignment = "routes"' + extra) + goals
        )
        return path

    assert load_mission(mission(40)).planner.time_limit_s == DEFAULT_ROUTE_TIME_LIMIT_S
    assert load_mission(mission(600)).planner.time_limit_s == pytest.approx(18.0)
    assert load_mission(mission(600, "\ntime_limit_s = 2")).planner.time_limit_s == 2.0
    assert default_route_time_limit_s(200) == pytest.approx(6.0)
    assert default_route_time_limit_s(5000) == ROUTE_TIME_MAX_S  # a file sets more if it wants
