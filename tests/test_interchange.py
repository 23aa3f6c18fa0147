"""Mission interchange: .plan and WPL 110 files that gcs writes, reads back, and MAVSDK reads."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from fly_support import free_udp_port
from mavsdk_support import heartbeat_sender, mavsdk_import

from gcs.cli.main import main
from gcs.core.mission_build import build_vehicle_mission
from gcs.errors import GcsError
from gcs.mission.interchange import (
    InterchangeError,
    read_mission_file,
    read_qgc_plan,
    read_waypoints,
)
from gcs.mission.spec import load_mission
from gcs.planning.plan import plan_mission

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "missions" / "paper_4uav.toml"


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, list]]:
    """`gcs export` in both formats, and the missions the planner's paths give."""
    out = tmp_path_factory.mktemp("export")
    assert main(["export", str(PAPER), "--format", "plan", "--out", str(out)]) == 0
    assert main(["export", str(PAPER), "--format", "waypoints", "--out", str(out)]) == 0
    mission = load_mission(PAPER)
    plan = plan_mission(mission)
    agents = {a.id: a for a in mission.agents}
    goals = {g.id: g for g in mission.goals}
    expected = {
        aid: list(
            build_vehicle_mission(
                p, agents[aid].start_m, goals[p.goal].position_m, mission.flight,
                mission.world.geo_origin,
            ).items
        )
        for aid, p in plan.paths.items()
    }  # fmt: skip
    return out, expected


def test_export_writes_one_file_per_assigned_agent(exported: tuple[Path, dict]) -> None:
    out, expected = exported
    assert sorted(p.stem for p in out.glob("*.plan")) == sorted(expected)
    assert sorted(p.stem for p in out.glob("*.waypoints")) == sorted(expected)


def test_plan_file_has_qgc_structure(exported: tuple[Path, dict]) -> None:
    out, expected = exported
    data = json.loads((out / "A1.plan").read_text())
    assert data["fileType"] == "Plan" and data["version"] == 1
    m = data["mission"]
    assert m["version"] == 2 and m["firmwareType"] == 12 and len(m["plannedHomePosition"]) == 3
    assert [it["command"] for it in m["items"]] == [it.command for it in expected["A1"]]
    assert all(it["type"] == "SimpleItem" and len(it["params"]) == 7 for it in m["items"])
    assert data["geoFence"]["version"] == 2 and data["rallyPoints"]["version"] == 2


def test_round_trip_both_formats(exported: tuple[Path, dict]) -> None:
    out, expected = exported
    for aid, items in expected.items():
        for got in (read_qgc_plan(out / f"{aid}.plan"), read_waypoints(out / f"{aid}.waypoints")):
            assert len(got) == len(items)
            assert all(a.same_content(b) for a, b in zip(got, items, strict=True))
        commands = [it.command for it in read_mission_file(out / f"{aid}.waypoints")]
        # the schedule's start delay (NAV_DELAY, 93) comes first, if any; then the take-off
        assert commands[:2] == [93, 22] if commands[0] == 93 else commands[0] == 22


def test_waypoints_text_layout(exported: tuple[Path, dict]) -> None:
    out, expected = exported
    lines = (out / "A2.waypoints").read_text().splitlines()
    assert lines[0] == "QGC WPL 110"
    rows = [ln.split("\t") for ln in lines[1:]]
    assert all(len(r) == 12 for r in rows)
    assert rows[0][0] == "0" and rows[0][1] == "1"  # home row
    assert [int(r[3]) for r in rows[1:]] == [it.command for it in expected["A2"]]


def test_mavsdk_imports_what_gcs_wrote(exported: tuple[Path, dict]) -> None:
    out, expected = exported
    with free_udp_port() as port, heartbeat_sender(port):
        got = mavsdk_import(port, [out / "A3.plan"], [out / "A3.waypoints"])
    items = expected["A3"]
    plan_items = got["A3.plan"]
    wpl_items = got["A3.waypoints"][1:]  # Mission Planner files keep the home row
    for imported in (plan_items, wpl_items):
        assert [m.command for m in imported] == [it.command for it in items]
        assert [(m.x, m.y) for m in imported] == [(it.lat_e7, it.lon_e7) for it in items]
        assert all(abs(m.z - it.alt_m) < 1e-3 for m, it in zip(imported, items, strict=True))


@pytest.mark.parametrize(
    ("name", "text"),
    [
        ("bad.plan", "{not json"),
        ("wrong.plan", json.dumps({"fileType": "Fence"})),
        ("empty.plan", json.dumps({"fileType": "Plan", "mission": {"items": []}})),
        ("short.waypoints", "QGC WPL 110\n0\t1\t0\t16\n1\t0\t0\t16\t0\t0\n"),
        ("nohead.waypoints", "0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n"),
    ],
)
def test_bad_files_raise_interchange_error(tmp_path: Path, name: str, text: str) -> None:
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(InterchangeError) as info:
        read_mission_file(path)
    assert isinstance(info.value, GcsError) and name in str(info.value)


@pytest.mark.parametrize("sub", ["", "sub"])
def test_export_into_a_file_exits_2_with_one_line(
    tmp_path: Path, sub: str, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    out = blocker / sub if sub else blocker
    assert main(["export", str(PAPER), "--format", "plan", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "not a folder" in err and "Traceback" not in err
    assert blocker.read_text() == "x"
