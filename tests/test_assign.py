"""Assignment against brute force; Table II through the CLI; the Fig. 5-like scenario."""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gcs.errors import AssignmentError
from gcs.mission.spec import load_mission
from gcs.planning.assign import solve_assignment
from gcs.planning.plan import plan_mission

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

ROOT = Path(__file__).resolve().parent.parent


def gcs_cmd() -> list[str]:
    script = Path(sys.executable).parent / "gcs"
    return [str(script)] if script.exists() else [sys.executable, "-m", "gcs"]


def brute_force(c: np.ndarray, objective: str) -> tuple[int, float, float]:
    """(pairs, max, sum) of the best assignment: most pairs, then the objective."""
    n, m = c.shape
    best: tuple[int, float, float] | None = None
    rows_sets = [tuple(range(n))] if n <= m else list(itertools.combinations(range(n), m))
    for rows in rows_sets:
        for cols in itertools.permutations(range(m), len(rows)):
            chosen = [c[r, k] for r, k in zip(rows, cols, strict=True) if np.isfinite(c[r, k])]
            key = (len(chosen), max(chosen, default=0.0), sum(chosen))
            if best is None or _better(key, best, objective):
                best = key
    assert best is not None
    return best


def _better(a: tuple[int, float, float], b: tuple[int, float, float], objective: str) -> bool:
    if a[0] != b[0]:
        return a[0] > b[0]
    if objective == "sum":
        return a[2] < b[2] - 1e-9
    return (a[1], a[2]) < (b[1] - 1e-9, b[2] - 1e-9) if a[1] != b[1] else a[2] < b[2] - 1e-9


def random_costs(seed: int, shape: tuple[int, int], p_inf: float) -> np.ndarray:
    rng = np.random.default_rng(seed)
    c = rng.integers(1, 30, size=shape).astype(float)  # small integers: many ties
    c[rng.random(shape) < p_inf] = np.inf
    return c


SHAPES = [(1, 1), (2, 2), (4, 4), (5, 5), (7, 7), (5, 3), (3, 6), (7, 4), (2, 7)]


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("objective", ["sum", "bottleneck"])
@pytest.mark.parametrize("p_inf", [0.0, 0.3])
def test_against_brute_force(shape: tuple[int, int], objective: str, p_inf: float) -> None:
    for seed in range(3):
        c = random_costs(seed * 100 + shape[0] * 10 + shape[1], shape, p_inf)
        k, worst, total = brute_force(c, objective)
        a = solve_assignment(c, objective, allow_partial=True)  # type: ignore[arg-type]
        assert len(a.pairs) == k
        assert all(np.isfinite(c[i, j]) for i, j in a.pairs)
        assert a.total_cost == pytest.approx(total)
        if objective == "bottleneck" or k == 0:
            assert a.max_cost == pytest.approx(worst)
        assert len(set(i for i, _ in a.pairs)) == len(a.pairs) == len(set(j for _, j in a.pairs))
        assert len(a.unassigned_agents) == shape[0] - k
        assert len(a.unserved_goals) == shape[1] - k
        if k < min(shape):
            with pytest.raises(AssignmentError, match="no complete assignment"):
                solve_assignment(c, objective)  # type: ignore[arg-type]


def test_bottleneck_trades_sum_for_the_largest_cost() -> None:
    c = np.array([[1.0, 10.0], [10.0, 100.0]])
    assert solve_assignment(c, "sum").pairs == ((0, 1), (1, 0))  # 20 < 101
    a = solve_assignment(c, "bottleneck")
    assert a.pairs == ((0, 1), (1, 0)) and a.max_cost == 10.0
    c = np.array([[1.0, 5.0], [2.0, 50.0]])
    assert solve_assignment(c, "sum").pairs == ((0, 1), (1, 0))  # 7 < 51
    c = np.array([[1.0, 30.0], [20.0, 25.0]])
    assert solve_assignment(c, "sum").pairs == ((0, 0), (1, 1))  # 26 < 50
    b = solve_assignment(c, "bottleneck")
    assert b.pairs == ((0, 0), (1, 1)) and b.max_cost == 25.0


def test_infeasible_names_the_goals_that_cannot_be_served() -> None:
    c = np.array([[1.0, np.inf, 3.0], [2.0, np.inf, 4.0], [5.0, np.inf, 6.0]])
    with pytest.raises(AssignmentError, match="T2 cannot be reached by any agent"):
        solve_assignment(c, goal_names=["T1", "T2", "T3"])
    # Hall's condition fails without an all-unreachable column: A1 and A2 both need T1
    c = np.array([[1.0, np.inf, np.inf], [2.0, np.inf, np.inf], [3.0, 1.0, 2.0]])
    with pytest.raises(AssignmentError, match="only 2 goals can be served at once"):
        solve_assignment(c, goal_names=["T1", "T2", "T3"])


def test_table_ii_from_table_i_through_the_cli() -> None:
    csv = ROOT / "missions" / "paper_table1.csv"
    out = subprocess.run(
        [*gcs_cmd(), "assign", "--costs", str(csv), "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    data = json.loads(out.stdout)
    pairs = {(p["agent"], p["goal"]) for p in data["assignment"]}
    assert pairs == {("A1", "T2"), ("A2", "T1"), ("A3", "T3"), ("A4", "T4")}
    assert round(data["total_cost"], 4) == 206.4657
    table = subprocess.run(
        [*gcs_cmd(), "assign", "--costs", str(csv)], capture_output=True, text=True, check=True
    ).stdout
    assert "206.4657" in table and "67.7483" in table


@pytest.mark.parametrize(
    ("text", "where"),
    [
        ("Agent,T1,T2\nA1,1.0,abc\nA2,2.0,3.0\n", "row 2, column 3"),
        ("Agent,T1,T2\nA1,1.0,2.0\nA2,2.0\n", "row 3"),
        ("Agent,T1,T1\nA1,1.0,2.0\n", "row 1, column 3: duplicate goal id"),
        ("Agent,T1,T2\nA1,1.0,2.0\nA1,2.0,3.0\n", "row 3, column 1: duplicate agent id"),
        ("Agent,T1,T2\nA1,-1.0,2.0\n", "row 2, column 2: cost must be >= 0"),
    ],
)
def test_csv_errors_name_file_row_and_column(tmp_path: Path, text: str, where: str) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text(text)
    out = subprocess.run(
        [*gcs_cmd(), "assign", "--costs", str(bad)], capture_output=True, text=True
    )
    assert out.returncode == 2
    assert str(bad) in out.stderr and where in out.stderr
    assert "Traceback" not in out.stderr


def test_csv_empty_and_inf_cells_are_unreachable(tmp_path: Path) -> None:
    from gcs.cli.assign import read_costs

    path = tmp_path / "m.csv"
    path.write_text("Agent,T1,T2,T3\nA1,1.5,,inf\nA2,2.0,3.0,4.0\n")
    agents, goals, costs = read_costs(path)
    assert agents == ["A1", "A2"] and goals == ["T1", "T2", "T3"]
    assert costs[0, 0] == 1.5 and math.isinf(costs[0, 1]) and math.isinf(costs[0, 2])
    a = solve_assignment(costs, goal_names=goals)
    assert a.pairs == ((0, 0), (1, 1)) and a.unserved_goals == (2,)


def test_euclidean_nearest_agent_is_not_the_one_assigned() -> None:
    mission = load_mission(ROOT / "missions" / "fig5_nearest_not_assigned.toml")
    result = plan_mission(mission)
    t2 = next(g for g in mission.goals if g.id == "T2")
    nearest = min(mission.agents, key=lambda a: math.dist(a.start_m, t2.position_m))
    assert nearest.id == "A1"
    served_by = {p.goal: a for a, p in result.paths.items()}
    assert served_by["T2"] == "A2"
    assert result.assignment.unserved_goals == ()
