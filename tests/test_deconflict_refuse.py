"""Refusals before anything flies (exit 2, naming them), the hover alternative, and the
deconfliction keys of ``gcs plan --json`` and its printed schedule."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from deconflict_support import write_mission
from fly_support import ROOT, assert_no_traceback, gcs

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

BOUNDS = ((-4.0, -4.0, -1.0), (4.0, 4.0, 2.2))
ROOF = ((0.0, 0.0, -1.0), (2.0, 2.0, 0.6))
"""A building 1.6 m tall: its roof at z = 0.6 is ground."""


def _plan(path: Path, *extra: str) -> tuple[int, str]:
    proc = gcs("plan", str(path), *extra)
    assert_no_traceback(proc)
    return proc.returncode, proc.stdout + proc.stderr


def test_starts_closer_than_the_separation_are_refused(tmp_path: Path) -> None:
    path = write_mission(
        tmp_path / "m.toml", BOUNDS, [], [(-3.0, -3.0, 0.0), (-2.4, -3.0, 0.0)],
        [(3.0, 3.0, 1.0), (3.0, 1.0, 1.0)],
    )  # fmt: skip
    code, out = _plan(path)
    assert code == 2, out
    assert "agents[1].start_m" in out and "A1 and A2" in out and "0.60 m" in out


def test_goals_closer_than_the_separation_are_refused(tmp_path: Path) -> None:
    path = write_mission(
        tmp_path / "m.toml", BOUNDS, [], [(-3.0, -3.0, 0.0), (-1.0, -3.0, 0.0)],
        [(3.0, 3.0, 1.0), (3.0, 2.2, 1.0)],
    )  # fmt: skip
    code, out = _plan(path)
    assert code == 2, out
    assert "goals[1].position_m" in out and "T1 and T2" in out


@pytest.mark.parametrize("at_goal", ["land", "hover"])
def test_a_goal_over_a_roof_edge_is_refused_unless_hovering(tmp_path: Path, at_goal: str) -> None:
    path = write_mission(
        tmp_path / "m.toml", BOUNDS, [ROOF], [(-3.0, -3.0, 0.0), (-1.0, -3.0, 0.0)],
        [(2.05, 1.0, 1.4), (-3.0, 2.0, 1.0)], flight=f'at_goal = "{at_goal}"',
    )  # fmt: skip
    code, out = _plan(path, "--json")
    if at_goal == "land":
        assert code == 2, out
        assert "goals[0].position_m" in out and "goal T1" in out and "edge" in out
    else:
        assert code == 0, out


def test_a_goal_on_a_roof_is_a_landing(tmp_path: Path) -> None:
    path = write_mission(
        tmp_path / "m.toml", BOUNDS, [ROOF], [(-3.0, -3.0, 0.0), (-1.0, -3.0, 0.0)],
        [(1.0, 1.0, 1.4), (-3.0, 2.0, 1.0)],
    )  # fmt: skip
    code, out = _plan(path, "--json")
    assert code == 0, out


def test_plan_json_and_the_printed_schedule() -> None:
    door = ROOT / "missions" / "door_6uav.toml"
    code, out = _plan(door, "--json")
    assert code == 0, out
    data = json.loads(out)
    assert set(data["schedule"]) == set(data["agents"])
    for s in data["schedule"].values():
        assert s["start_delay_s"] >= 0.0 and len(s["waypoint_times_s"]) >= 2
        assert s["waypoint_times_s"] == sorted(s["waypoint_times_s"])
    assert data["predicted_min_separation_m"] >= data["separation_m"] - 1e-3
    assert data["conflicts"] and all(c["resolved_by"] for c in data["conflicts"])
    assert data["unresolved_conflicts"] == [] and data["deconflicted"] is True
    code, out = _plan(door, "--json", "--no-deconflict")
    bare = json.loads(out)
    assert bare["deconflicted"] is False and bare["unresolved_conflicts"]
    assert all(s["start_delay_s"] == 0.0 for s in bare["schedule"].values())
    assert bare["predicted_min_separation_m"] < 1.0
    code, out = _plan(door)
    shown = f"predicted minimum separation: {data['predicted_min_separation_m']:.2f} m"
    assert code == 0 and "Schedule" in out and shown in out
    assert "conflict A1-A2" in out
