"""``[[goals]] assigned_to``: a labelled goal goes to its agent whatever the costs say (issue
13, item 4), in the full and the lazy matrix, in a re-plan of a subset (a pinned goal whose
agent is not planned for stays unserved), and a bad pin is a one-line error (exit 2)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from gcs.cli.main import main
from gcs.errors import AssignmentError, MissionError
from gcs.mission.spec import load_mission
from gcs.planning.plan import plan_mission

TWO = """name = "pins"
[world]
bounds_min_m = [-6.0, -6.0, 0.0]
bounds_max_m = [6.0, 6.0, 3.0]
resolution_m = 0.5
[[agents]]
id = "A1"
start_m = [-4.0, -4.0, 0.0]
[[agents]]
id = "A2"
start_m = [4.0, -4.0, 0.0]
[[agents]]
id = "A3"
start_m = [0.0, -4.0, 0.0]
[[goals]]
id = "T1"
position_m = [-4.0, 4.0, 1.5]
PIN1
[[goals]]
id = "T2"
position_m = [4.0, 4.0, 1.5]
PIN2
"""


def _mission(tmp_path: Path, pin1: str = "", pin2: str = "", extra: str = "") -> Path:
    path = tmp_path / "pins.toml"
    path.write_text(TWO.replace("PIN1", pin1).replace("PIN2", pin2) + extra)
    return path


def _assignment(result: object) -> dict[str, str]:
    return {aid: p.goal for aid, p in result.paths.items()}  # type: ignore[attr-defined]


@pytest.mark.parametrize("full", [True, False], ids=["full", "lazy"])
def test_a_pinned_goal_goes_to_its_agent_against_the_costs(tmp_path: Path, full: bool) -> None:
    free = plan_mission(load_mission(_mission(tmp_path)), full_matrix=full)
    assert _assignment(free) == {"A1": "T1", "A2": "T2"}  # the optimum, no pin
    mission = load_mission(_mission(tmp_path, 'assigned_to = "A2"', 'assigned_to = "A1"'))
    assert [g.assigned_to for g in mission.goals] == ["A2", "A1"]
    pinned = plan_mission(mission, full_matrix=full)
    assert _assignment(pinned) == {"A2": "T1", "A1": "T2"}  # crossing, as labelled
    assert pinned.assignment.total_cost > free.assignment.total_cost
    assert list(pinned.assignment.unassigned_agents) == [2]  # A3: both goals are taken


def test_the_pinned_agent_takes_no_other_goal_while_its_own_is_planned(tmp_path: Path) -> None:
    """A3, pinned to T2, is nearest to nobody's goal; A1 and A2 share the rest."""
    mission = load_mission(_mission(tmp_path, "", 'assigned_to = "A3"'))
    result = plan_mission(mission)
    assert _assignment(result)["A3"] == "T2"
    assert _assignment(result)["A1"] == "T1"


def test_a_replan_without_the_pinned_agent_leaves_its_goal_unserved(tmp_path: Path) -> None:
    mission = load_mission(_mission(tmp_path, 'assigned_to = "A2"'))
    starts = {a.id: (a.start_m[0], a.start_m[1], 1.0) for a in mission.agents}
    result = plan_mission(
        mission, starts_m=starts, agent_ids=["A1", "A3"], goal_ids=["T1", "T2"],
        allow_partial=True,
    )  # fmt: skip
    assert "T1" not in _assignment(result).values()  # A2 (lost) was its only server
    assert result.goals[result.assignment.unserved_goals[0]] == "T1"
    with pytest.raises(AssignmentError):
        plan_mission(mission, starts_m=starts, agent_ids=["A1", "A3"], goal_ids=["T1"])
    # with the pinned goal served already, its agent may take another
    again = plan_mission(mission, starts_m=starts, agent_ids=["A2"], goal_ids=["T2"])
    assert _assignment(again) == {"A2": "T2"}
    assert math.isfinite(again.assignment.total_cost)


@pytest.mark.parametrize(
    ("pin1", "pin2", "extra", "field", "needle"),
    [
        ('assigned_to = "A9"', "", "", "goals[0].assigned_to", "'A9' is not an agent"),
        ('assigned_to = "A1"', 'assigned_to = "A1"', "", "goals[1].assigned_to",
         "A1 is already assigned T1"),
        ("assigned_to = 3", "", "", "goals[0].assigned_to", ""),
        ('assigned_to = "A1"', "", '[planner]\nassignment = "routes"\n', "goals[0].assigned_to",
         'is for "one-to-one" missions'),
    ],
    ids=["unknown", "twice", "not-a-name", "routes"],
)  # fmt: skip
def test_a_bad_pin_is_refused_naming_file_and_field(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    pin1: str,
    pin2: str,
    extra: str,
    field: str,
    needle: str,
) -> None:
    path = _mission(tmp_path, pin1, pin2, extra)
    with pytest.raises(MissionError) as exc:
        load_mission(path)
    assert field in str(exc.value) and needle in str(exc.value), str(exc.value)
    assert main(["plan", str(path)]) == 2  # the command line, in this process
    err = capsys.readouterr().err
    (line,) = err.strip().splitlines()
    assert str(path) in line and field in line and "Traceback" not in err, line


def test_gcs_plan_says_which_goals_are_pinned(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _mission(tmp_path, 'assigned_to = "A2"')
    assert main(["plan", str(path)]) == 0
    out = capsys.readouterr().out
    assert "pinned by assigned_to: T1 to A2" in out, out


def test_the_ring_mission_swaps_every_vehicle_with_the_antipodal_one() -> None:
    """missions/ring_8uav.toml: the pins ask for the swap the optimum never picks (every
    path through the centre at once); the ground station's deconfliction then keeps every
    pair apart with start delays and re-planned paths."""
    ring = Path(__file__).resolve().parent.parent / "missions" / "ring_8uav.toml"
    mission = load_mission(ring)
    result = plan_mission(mission)
    assert _assignment(result) == {f"A{k}": f"T{k}" for k in range(1, 9)}
    for agent, goal in zip(mission.agents, mission.goals, strict=True):
        assert math.dist(agent.start_m[:2], (-goal.position_m[0], -goal.position_m[1])) < 1e-6
    dec = result.deconfliction
    assert dec is not None and len(dec.conflicts_before) >= 20 and not dec.unresolved
    assert dec.predicted_min_separation_m >= mission.flight.separation_m
