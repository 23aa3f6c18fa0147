"""Pure parts of live re-assignment: missions from where a vehicle is, who may take a goal,
lost and heard-again detection, and the checkpoint round trip (hand values, no I/O)."""

from __future__ import annotations

import math
from pathlib import Path

from gcs.core import events as ev
from gcs.core.checkpoint import restore, state_json
from gcs.core.fleet import FleetCore
from gcs.core.mission_build import build_continuation_mission, build_vehicle_mission
from gcs.core.monitor import VehicleRun, silence_s
from gcs.core.reassign import (
    Reassignment,
    is_flying_to_goal,
    is_free,
    open_goals,
    unserved_goals,
)
from gcs.frames import GeoOrigin
from gcs.link.vehicle_state import VehicleSnapshot
from gcs.mission.spec import Agent, FlightSpec, load_mission
from gcs.planning.plan_types import PathPlan

GEO = GeoOrigin(65.6177, 22.1370, 10.0)
PATH = PathPlan("A1", "T1", 10.0, (), ((0.2, 0.2, 1.0), (2.2, 0.2, 1.0), (4.2, 0.2, 1.0)), 4.0, 1.0)
DATA = Path(__file__).parent / "data"


def test_in_flight_mission_has_no_take_off_and_lands_at_the_goal() -> None:
    m = build_continuation_mission(PATH, (0.2, 0.2, 1.0), (4.0, 0.0, 1.0), FlightSpec(), GEO,
                                   airborne=True)  # fmt: skip
    assert [it.command for it in m.items] == [16, 16, 21]
    assert m.goal_seq == 1 and m.route_m[m.goal_seq] == (4.0, 0.0, 1.0)
    assert [it.seq for it in m.items] == [0, 1, 2] and m.items[0].current
    ground = build_continuation_mission(PATH, (0.2, 0.2, 0.0), (4.0, 0.0, 1.0), FlightSpec(), GEO,
                                        airborne=False)  # fmt: skip
    assert [it.command for it in ground.items] == [22, 16, 16, 21]


def _run(**kw: object) -> VehicleRun:
    run = VehicleRun(Agent("A1", (0.0, 0.0, 0.0)), 1)
    for k, v in kw.items():
        setattr(run, k, v)
    return run


def test_who_may_take_a_goal() -> None:
    m = build_vehicle_mission(PATH, (0.0, 0.0, 0.0), (4.0, 0.0, 1.0), FlightSpec(), GEO)
    flying = _run(mission=m, started_wall_s=1.0)
    assert is_flying_to_goal(flying) and not is_free(flying, reuse=True)
    spare = _run()
    assert is_free(spare, reuse=False) and not is_flying_to_goal(spare)
    done = _run(mission=m, started_wall_s=1.0, goal_reached=True, landed=True)
    assert is_free(done, reuse=True) and not is_free(done, reuse=False)
    for bad in (_run(lost=True), _run(crashed=True), _run(lost=True, returned=True)):
        assert not is_free(bad, reuse=True)
    assert not is_flying_to_goal(_run(mission=m, started_wall_s=1.0, lost=True))


def test_silence_counts_any_message_and_the_vehicle_comes_back() -> None:
    snap = VehicleSnapshot(sysid=1, heartbeats=3, last_heartbeat_s=10.0, last_heard_s=12.0)
    assert silence_s(snap, 14.0) == 2.0
    assert silence_s(VehicleSnapshot(sysid=1), 14.0) == math.inf
    run = _run()
    out = run.update(snap, [], 0.4, 3.0, 15.5)
    assert [type(e) for e in out] == [ev.VehicleLost] and run.lost
    back = VehicleSnapshot(sysid=1, heartbeats=4, last_heartbeat_s=20.0, last_heard_s=20.0)
    assert [type(e) for e in run.update(back, [], 0.4, 3.0, 20.5)] == [ev.VehicleReturned]
    assert run.returned and run.update(back, [], 0.4, 3.0, 21.0) == []


def test_checkpoint_round_trip_keeps_goals_missions_and_progress() -> None:
    from gcs.planning.plan import plan_mission

    mission = load_mission(DATA / "fly_2v3g.toml")
    core = FleetCore(mission)
    core.set_plan(plan_mission(mission))
    a1, a2 = core.runs["A1"], core.runs["A2"]
    assert a1.mission is not None and a1.goal is not None and a2.goal is not None
    a1.started_wall_s = a2.started_wall_s = 5.0
    a1.goal_reached, a1.airborne = True, True
    core.reached_goals.add(a1.goal.id)
    assert open_goals(core) == [g.id for g in mission.goals if g.id != a1.goal.id]
    assert unserved_goals(core) == [g for g in open_goals(core) if g != a2.goal.id]
    a2.held = True  # e.g. its re-assigned mission failed to upload: never re-used
    import json

    from gcs.run.folder import json_safe

    state = json.loads(json.dumps(json_safe(state_json(core, "fly", {"urls": []}))))
    fresh = FleetCore(mission)
    restore(fresh, state)
    b1 = fresh.runs["A1"]
    assert b1.goal == a1.goal and b1.goal_reached and b1.airborne
    assert b1.mission is not None
    assert all(x.same_content(y) for x, y in zip(b1.mission.items, a1.mission.items, strict=True))
    assert b1.mission.goal_seq == a1.mission.goal_seq
    assert fresh.reached_goals == core.reached_goals
    assert b1.started_wall_s is not None and abs(b1.started_wall_s - 5.0) < 0.01
    assert fresh.runs["A2"].held and not b1.held


def test_held_vehicles_neither_fly_to_a_goal_nor_take_one() -> None:
    m = build_vehicle_mission(PATH, (0.0, 0.0, 0.0), (4.0, 0.0, 1.0), FlightSpec(), GEO)
    assert not is_flying_to_goal(_run(mission=m, started_wall_s=1.0, held=True))
    assert not is_free(_run(held=True), reuse=True)
    done = _run(mission=m, started_wall_s=1.0, goal_reached=True, landed=True, held=True)
    assert not is_free(done, reuse=True)


def test_a_failed_upload_leaves_the_record_and_survives_the_checkpoint() -> None:
    import json

    from gcs.run.folder import json_safe

    planned = Reassignment(
        t_unix_s=1.0, t_sim_s=2.0, reason="A1 was lost (no heartbeat)",
        old_assignment={"A1": "T1", "A2": "T2"}, new_assignment={"A2": "T1", "A3": "T2"},
        costs={"A2": 3.0, "A3": 4.0}, total_cost=7.0, unserved_goals=(), plan_s=0.1,
    )  # fmt: skip
    flown = planned.flown({"A2": True, "A3": False}, {"A3": "T2: rejected"})
    assert flown.new_assignment == {"A2": "T1"} and flown.costs == {"A2": 3.0}
    assert flown.total_cost == 3.0 and flown.unserved_goals == ("T2",)
    rec = flown.to_json()
    assert rec["uploaded"] == {"A2": True, "A3": False} and rec["failed"] == {"A3": "T2: rejected"}
    assert flown.event().failed == {"A3": "T2: rejected"}
    mission = load_mission(DATA / "fly_3v2g.toml")
    core = FleetCore(mission)
    core.reassignments.append(flown)
    state = json.loads(json.dumps(json_safe(state_json(core, "fly", {"urls": []}))))
    fresh = FleetCore(mission)
    restore(fresh, state)
    (back,) = fresh.reassignments
    assert back.to_json() == rec
