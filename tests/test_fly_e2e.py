"""`gcs fly` end to end on real sitl-sim processes over loopback UDP, accelerated."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fly_support import (
    DATA,
    PAPER,
    assert_no_traceback,
    free_udp_port,
    gcs,
    load_run,
    port_offset_of,
    tlog_messages,
)
from mavsdk_support import heartbeat_sender, mavsdk_import

from gcs.mission.spec import load_mission
from gcs.planning.plan import plan_mission
from sitl_sim import Fleet
from sitl_sim.process.ports import reserve_block

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

SPEED = "20"


def _fly(mission: Path, out: Path, *extra: str) -> dict[str, Any]:
    """gcs fly on its embedded simulator (ports: auto); the report; the offset it chose is
    printed once and recorded in state.json."""
    proc = gcs("fly", str(mission), "--speed", SPEED, "--out", str(out), "--json", *extra)
    assert_no_traceback(proc)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report: dict[str, Any] = json.loads(proc.stdout)
    assert f"report: {out / 'report.json'}" in proc.stderr
    k = port_offset_of(proc.stderr)
    assert k != 0 and json.loads((out / "state.json").read_text())["options"]["port_offset"] == k
    report["port_offset"] = k
    return report


def _check_reached(report: dict[str, Any], mission: Path) -> None:
    acc = load_mission(mission).flight.acceptance_radius_m
    for v in report["vehicles"]:
        assert not v["crashed"] and not v["lost"], v
        if v["goal"] is None:
            assert v["flown_length_m"] < 0.05 and v["flight_time_s"] is None, v
            continue
        assert v["goal_reached"] and v["landed"], v
        assert v["final_distance_to_goal_m"] <= acc, v
        assert v["flown_length_m"] > 0.5 * v["planned_route_length_m"], v


def test_paper_mission_flies_to_the_planned_assignment(tmp_path: Path) -> None:
    out = tmp_path / "run"
    report = _fly(PAPER, out, "--timeout", "150")
    _check_reached(report, PAPER)
    planned = plan_mission(load_mission(PAPER))
    expected = {aid: p.goal for aid, p in planned.paths.items()}
    assert report["assignment"] == expected == {"A1": "T2", "A2": "T1", "A3": "T3", "A4": "T4"}
    run = load_run(out)
    assert run["plan"]["assignment"] == [
        {"agent": a, "goal": g, "cost": pytest.approx(planned.cost_matrix[i, j])}
        for (i, j), (a, g) in zip(planned.assignment.pairs, expected.items(), strict=True)
    ]
    kinds = [e["event"] for e in run["events"]]
    assert kinds.count("goal_reached") == 4 and kinds.count("landed") == 4
    assert kinds[-1] == "flight_ended" and run["events"][-1]["success"] is True
    for v in report["vehicles"]:
        assert v["min_clearance_m"] > 0.3 and v["min_separation_m"] > 0.3, v
    assert (out / "report.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    _check_tlogs(out, {f"A{i}_sys{i}.tlog": i for i in range(1, 5)})
    _check_mission_files(out, ["A1", "A2", "A3", "A4"])
    _check_flown_goals_from_tlogs(out, expected)


def _check_flown_goals_from_tlogs(out: Path, expected: dict[str, str]) -> None:
    """Independently of the report: each vehicle's closest goal, from its raw telemetry."""
    mission = load_mission(PAPER)
    geo = mission.world.geo_origin
    goals = {g.id: np.array(g.position_m) for g in mission.goals}
    for n, agent in enumerate(mission.agents, start=1):
        pos = np.array(
            [
                geo.global_to_world(m.lat / 1e7, m.lon / 1e7, m.alt / 1000.0)
                for m in tlog_messages(out / f"{agent.id}_sys{n}.tlog")
                if m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() == n
            ]
        )
        closest = {g: float(np.min(np.linalg.norm(pos - p, axis=1))) for g, p in goals.items()}
        best = min(closest, key=closest.__getitem__)
        assert best == expected[agent.id] and closest[best] <= 0.4, (agent.id, closest)


def _check_tlogs(out: Path, expected: dict[str, int]) -> None:
    assert sorted(p.name for p in out.glob("*.tlog")) == sorted(expected)
    for name, sysid in expected.items():
        msgs = tlog_messages(out / name)
        from_vehicle = {m.get_type() for m in msgs if m.get_srcSystem() == sysid}
        to_vehicle = [m for m in msgs if m.get_srcSystem() == 255]
        assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "MISSION_ACK"} <= from_vehicle
        assert all(getattr(m, "target_system", sysid) == sysid for m in to_vehicle), (
            "a message for another vehicle went into this vehicle's log"
        )
        sent = {m.get_type() for m in to_vehicle}
        assert {"MISSION_COUNT", "MISSION_ITEM_INT", "COMMAND_LONG"} <= sent


def _check_mission_files(out: Path, agents: list[str]) -> None:
    folder = out / "missions"
    plans = [folder / f"{a}.plan" for a in agents]
    wpls = [folder / f"{a}.waypoints" for a in agents]
    with free_udp_port() as port, heartbeat_sender(port):
        got = mavsdk_import(port, plans, wpls)
    for a in agents:
        from_plan, from_wpl = got[f"{a}.plan"], got[f"{a}.waypoints"][1:]
        first = 1 if from_plan[0].command == 93 else 0  # NAV_DELAY: the schedule's start delay
        assert from_plan[first].command == 22 and from_plan[-1].command == 21
        assert [(m.command, m.x, m.y) for m in from_plan] == [
            (m.command, m.x, m.y) for m in from_wpl
        ]


def test_more_goals_than_vehicles(tmp_path: Path) -> None:
    mission = DATA / "fly_2v3g.toml"
    report = _fly(mission, tmp_path / "run", "--timeout", "90")
    _check_reached(report, mission)
    run = load_run(tmp_path / "run")
    assert len(report["assignment"]) == 2
    assert run["plan"]["unserved_goals"] == ["T1"]
    ready = next(e for e in run["events"] if e["event"] == "plan_ready")
    assert ready["unserved_goals"] == ["T1"]


def test_more_vehicles_than_goals_next_to_a_taken_port_block(tmp_path: Path) -> None:
    """The default (auto) offset flies next to a block that another simulator holds."""
    mission = DATA / "fly_3v2g.toml"
    held = reserve_block(3)  # the block auto would have taken first
    try:
        report = _fly(mission, tmp_path / "run", "--timeout", "90")
    finally:
        held.release()
    assert report["port_offset"] not in (held.offset, 0)
    _check_reached(report, mission)
    idle = [v for v in report["vehicles"] if v["goal"] is None]
    assert [v["agent"] for v in idle] == load_run(tmp_path / "run")["plan"]["unassigned_agents"]
    assert len(idle) == 1 and not idle[0]["landed"]


def test_connect_to_a_separately_started_sim_by_sysid(tmp_path: Path) -> None:
    """sitl-sim started on its own; gcs fly listens on the shared GCS port, matches sysids."""
    mission = DATA / "fly_2v2g_sysids.toml"
    with Fleet(mission, speed=20, log_dir=tmp_path / "sim") as fleet:
        proc = gcs(
            "fly", str(mission), "--connect", fleet.vehicles[0].gcs_pymavlink_url,
            "--out", str(tmp_path / "run"), "--timeout", "90", "--json",
        )  # fmt: skip
    assert_no_traceback(proc)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout)
    _check_reached(report, mission)
    assert {v["agent"]: v["sysid"] for v in report["vehicles"]} == {"A1": 7, "A2": 3}
    _check_tlogs(tmp_path / "run", {"A1_sys7.tlog": 7, "A2_sys3.tlog": 3})


def test_fly_a_qgc_plan_file_on_one_vehicle(tmp_path: Path) -> None:
    mission = DATA / "fly_2v2g.toml"
    exported = tmp_path / "export"
    assert gcs("export", str(mission), "--format", "plan", "--out", str(exported)).returncode == 0
    plan_file = exported / "A2.plan"
    report = _fly(
        mission, tmp_path / "run", "--mission-file", str(plan_file),
        "--timeout", "60",
    )  # fmt: skip
    flown = {v["agent"]: v for v in report["vehicles"]}
    assert flown["A1"]["goal"] == "A2" and flown["A2"]["goal"] is None
    assert flown["A1"]["goal_reached"] and flown["A1"]["landed"]
    t2 = next(g for g in load_mission(mission).goals if g.id == "T2").position_m
    assert flown["A1"]["goal_position_m"] == pytest.approx(list(t2), abs=0.02)
