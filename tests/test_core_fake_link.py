"""The flight core on a fake fleet (tests/fake_link.py): whole flights, re-assignment after
a loss, holds of vehicles heard again, landing of held vehicles at the end, failed uploads,
timeouts and resume, in-process in milliseconds (no simulator, no sockets)."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from fake_link import FakeLink

from gcs.core import events as ev
from gcs.core.checkpoint import restore, state_json
from gcs.core.fleet import FleetCore
from gcs.core.outcome import Ending, Outcome
from gcs.core.resume_progress import recognise_unwatched_progress
from gcs.mission.items import MAV_CMD_NAV_LAND
from gcs.mission.spec import Mission, load_mission

DATA = Path(__file__).parent / "data"


def _core(name: str, **kw: object) -> tuple[FleetCore, FakeLink, list[ev.Event]]:
    """A planned, uploaded and started core on a fake fleet (separation watch off unless
    asked: the fake jumps from item to item)."""
    mission = load_mission(DATA / name)
    bus = ev.EventBus()
    seen: list[ev.Event] = []
    bus.subscribe(seen.append)
    core = FleetCore(mission, bus, separation_watch=bool(kw.pop("watch", False)))
    core.supervisor.period_s = 0.0
    link = _fleet(mission)
    core.poll_checks.append(link.step)
    core.attach(link, 1.0)
    core.plan()
    core.upload()
    core.go()
    return core, link, seen


def _fleet(mission: Mission) -> FakeLink:
    homes = {i + 1: a.start_m for i, a in enumerate(mission.agents)}
    return FakeLink(mission.world.geo_origin, homes)


def _once(cond: Callable[[], bool], act: Callable[[], None]) -> Callable[[], None]:
    """A poll check that acts once, the first time ``cond()`` holds."""
    done = [False]

    def check() -> None:
        if not done[0] and cond():
            done[0] = True
            act()

    return check


def _victim(core: FleetCore) -> tuple[str, int]:
    aid = next(a for a, r in core.runs.items() if r.assigned)
    return aid, core.runs[aid].sysid


def test_a_whole_flight_on_the_fake_fleet_succeeds() -> None:
    core, link, seen = _core("fly_2v2g.toml")
    result = core.fly_until_done(10.0)
    assert result.outcome is Outcome.SUCCESS and result.ending is Ending.FINISHED
    assert core.reached_goals == {"T1", "T2"}
    assert all(r.landed and r.goal_reached for r in core.runs.values())
    assert sum(isinstance(e, ev.Landed) for e in seen) == 2
    assert [w for s, w in link.sent if w == "arm"] == ["arm", "arm"]


def test_a_vehicle_still_armed_on_its_pad_is_armed_afresh() -> None:
    """Armed on the ground from an earlier flight, its auto-disarm timer runs from that
    landing; go() disarms it first, so the new arming (and COM_DISARM_PRFLT) starts now."""
    mission = load_mission(DATA / "fly_2v2g.toml")
    core = FleetCore(mission, ev.EventBus(), separation_watch=False)
    core.supervisor.period_s = 0.0
    link = _fleet(mission)
    link.vehicles[1].armed = True  # landed (ON_GROUND), not yet auto-disarmed
    core.attach(link, 1.0)
    core.plan()
    core.upload()
    core.go()
    armed_afresh = [w for s, w in link.sent if s == 1 and w in ("disarm", "arm")]
    assert armed_afresh == ["disarm", "arm"]
    assert [w for s, w in link.sent if s == 2 and w in ("disarm", "arm")] == ["arm"]


def test_a_lost_vehicle_s_goal_is_flown_by_the_spare() -> None:
    core, link, _seen = _core("fly_3v2g.toml")
    victim, sysid = _victim(core)
    goal = core.runs[victim].goal
    assert goal is not None
    core.poll_checks.append(_once(lambda: link.vehicles[sysid].in_air, lambda: link.silence(sysid)))
    result = core.fly_until_done(10.0, reassign=True)
    assert result.outcome is Outcome.SERVED_WITH_LOSSES, result.reason
    (re,) = core.reassignments
    taker = next(a for a, g in re.new_assignment.items() if g == goal.id)
    assert taker != victim and core.runs[taker].goal_reached
    assert core.runs[victim].lost and not core.runs[victim].goal_reached
    assert [x.agent for x in result.losses] == [victim]


def test_a_vehicle_heard_again_is_held_then_landed_at_the_end() -> None:
    core, link, seen = _core("fly_3v2g.toml")
    victim, sysid = _victim(core)
    core.poll_checks.append(_once(lambda: link.vehicles[sysid].in_air, lambda: link.silence(sysid)))
    core.poll_checks.append(_once(lambda: bool(core.reassignments), lambda: link.speak(sysid)))
    result = core.fly_until_done(10.0, reassign=True)
    run = core.runs[victim]
    assert run.returned and run.held
    assert (sysid, "hold") in link.sent and (sysid, "land") in link.sent
    assert link.sent.index((sysid, "hold")) < link.sent.index((sysid, "land"))
    assert not link.vehicles[sysid].in_air  # landed before the flight was judged
    assert any(isinstance(e, ev.VehicleReturned) for e in seen)
    assert result.outcome is Outcome.SUCCESS, result.reason  # heard again: accounted for


def test_a_held_vehicle_that_does_not_land_fails_the_flight() -> None:
    core, link, _seen = _core("fly_3v2g.toml")
    victim, sysid = _victim(core)
    core.poll_checks.append(_once(lambda: link.vehicles[sysid].in_air, lambda: link.silence(sysid)))
    core.poll_checks.append(_once(lambda: bool(core.reassignments), lambda: link.speak(sysid)))
    link.deny["land"] = "MAV_RESULT_DENIED"
    result = core.fly_until_done(10.0, reassign=True, land_patience_s=0.05)
    assert core.runs[victim].held
    assert result.outcome is Outcome.FAILED and result.ending is Ending.HELD_NOT_LANDED
    assert victim in result.reason


def test_a_failed_upload_holds_that_vehicle_and_never_reuses_it() -> None:
    core, link, seen = _core("fly_3v2g.toml")
    _victim_id, sysid = _victim(core)
    spare = next(a for a, r in core.runs.items() if not r.assigned)
    link.refuse_uploads.add(core.runs[spare].sysid)
    core.poll_checks.append(_once(lambda: link.vehicles[sysid].in_air, lambda: link.silence(sysid)))
    result = core.fly_until_done(10.0, reassign=True)
    first = core.reassignments[0]
    assert spare in first.failed and spare not in first.new_assignment
    assert core.runs[spare].held and not link.vehicles[core.runs[spare].sysid].armed
    assert result.outcome is Outcome.FAILED
    assert any(isinstance(e, ev.Alert) and "holding it" in e.message for e in seen)


def test_without_reassignment_a_loss_lands_the_others() -> None:
    core, link, _seen = _core("fly_2v2g.toml")
    victim, sysid = _victim(core)
    all_up = lambda: all(v.in_air for v in link.vehicles.values())  # noqa: E731
    core.poll_checks.append(_once(all_up, lambda: link.silence(sysid)))
    result = core.fly_until_done(10.0)
    assert result.ending is Ending.FINISHED  # the others landed: not a timeout
    others = [r.sysid for a, r in core.runs.items() if a != victim]
    assert all((s, "land") in link.sent for s in others)
    assert result.outcome is Outcome.FAILED and not core.reassignments


def test_a_timeout_is_typed_not_parsed() -> None:
    core, link, _seen = _core("fly_2v2g.toml")
    for v in link.vehicles.values():
        v.mode = "AUTO.LOITER"  # nobody flies on
    core.poll_checks.append(lambda: [link.hold(s) for s in link.vehicles])
    result = core.fly_until_done(0.05)
    assert result.ending is Ending.TIMED_OUT and result.timed_out
    assert result.outcome is Outcome.FAILED


def test_abort_holds_then_lands_every_flying_vehicle() -> None:
    core, link, _seen = _core("fly_2v2g.toml")
    assert core.wait(lambda: all(v.in_air for v in link.vehicles.values()), 5.0)
    link.sent.clear()
    core.abort()
    kinds = [w for _s, w in link.sent]
    assert kinds.count("hold") == 2 and kinds.count("land") == 2
    assert kinds.index("land") > max(i for i, k in enumerate(kinds) if k == "hold")
    assert core.wait(core.all_landed, 5.0)


def test_a_landing_that_ends_a_wait_is_recorded() -> None:
    """The wait's condition reads the link after the tick's poll: a vehicle that touches
    down between the two ends the wait, and the runs must say it landed (else the report
    of an interrupted flight calls it not landed, as on a loaded machine)."""
    core, link, _seen = _core("fly_2v2g.toml")
    core.poll_checks.remove(link.step)  # the vehicles move only when told
    while not all(v.in_air for v in link.vehicles.values()):
        link.step()
    core.supervisor.poll()
    assert all(r.airborne and not r.landed for r in core.runs.values())

    def touched_down() -> bool:  # the landing arrives as the condition looks
        for v in link.vehicles.values():
            v.mode = "AUTO.LAND"
            v.step(time.monotonic())
        return core.all_landed()

    assert core.wait(touched_down, 5.0)
    assert all(r.landed for r in core.runs.values())


def test_resume_counts_what_happened_unwatched_and_flies_on() -> None:
    core, link, _seen = _core("fly_2v2g.toml")
    first, sysid = _victim(core)
    assert core.wait(lambda: link.vehicles[sysid].in_air, 5.0)
    state = state_json(core, "fly", {"urls": []})
    for _ in range(40):  # the ground station is dead: the vehicles fly on, nobody polls
        link.step()
    assert not link.vehicles[sysid].in_air
    fresh = FleetCore(core.mission, separation_watch=False)
    fresh.supervisor.period_s = 0.0
    restore(fresh, state)
    fresh.poll_checks.append(link.step)
    fresh.attach(link, 1.0)
    counted = recognise_unwatched_progress(fresh)
    assert first in counted and fresh.runs[first].goal_reached and fresh.runs[first].landed
    result = fresh.fly_until_done(5.0)
    assert result.outcome is Outcome.SUCCESS, result.reason
    assert fresh.reached_goals == {"T1", "T2"}


def test_reassignment_is_a_function_of_a_fleet_view() -> None:
    from gcs.core import reassign as ra
    from gcs.core.mission_build import build_vehicle_mission
    from gcs.core.monitor import VehicleRun
    from gcs.link.vehicle_state import VehicleSnapshot
    from gcs.planning.plan import plan_mission
    from gcs.planning.world import VoxelWorld

    mission = load_mission(DATA / "fly_3v2g.toml")
    plan = plan_mission(mission)
    goals = {g.id: g for g in mission.goals}
    runs = {a.id: VehicleRun(a, i + 1) for i, a in enumerate(mission.agents)}
    for aid, path in plan.paths.items():
        run = runs[aid]
        run.goal, run.path, run.started_wall_s = goals[path.goal], path, 1.0
        run.mission = build_vehicle_mission(
            path, run.agent.start_m, goals[path.goal].position_m, mission.flight,
            mission.world.geo_origin,
        )  # fmt: skip
        run.airborne = True
    lost = next(iter(plan.paths))
    runs[lost].lost = True

    def snap(r: VehicleRun) -> VehicleSnapshot:
        x, y, _z = r.agent.start_m
        up = r.goal is not None
        return VehicleSnapshot(
            sysid=r.sysid, p_world_m=(x, y, 1.0 if up else 0.0), mission_seq=1,
            landed_state="IN_AIR" if up else "ON_GROUND",
        )  # fmt: skip

    snaps = {r.sysid: snap(r) for r in runs.values()}
    view = ra.FleetView(mission, VoxelWorld.from_spec(mission.world), runs, snaps, frozenset())
    re = ra.replan(view, f"{lost} was lost")
    assert re is not None and lost not in re.new_assignment
    assert sorted(re.new_assignment.values()) == ["T1", "T2"]
    missions = ra.continuation_missions(view, re)
    spare = next(a for a in runs if a not in plan.paths)
    assert spare in missions and missions[spare][1] is False  # from its pad: a take-off


def _hover(name: str, tmp_path: Path, edit: Callable[[str], str] = lambda s: s) -> str:
    """A copy of a test mission with ``[flight] at_goal = "hover"`` (and an edit)."""
    text = (DATA / name).read_text().replace("[flight]\n", '[flight]\nat_goal = "hover"\n')
    (tmp_path / name).write_text(edit(text))
    return str(tmp_path / name)


def test_a_hover_mission_finishes_and_lands_the_vehicles_at_their_goals(tmp_path: Path) -> None:
    """at_goal = "hover": a vehicle at its goal is done (no landing item to wait for); at the
    end the ground station lands it where it hovers (flat ground under it)."""
    core, link, _seen = _core(_hover("fly_2v2g.toml", tmp_path))
    result = core.fly_until_done(10.0)
    assert result.outcome is Outcome.SUCCESS and result.ending is Ending.FINISHED, result.reason
    assert core.reached_goals == {"T1", "T2"}
    assert sorted(s for s, w in link.sent if w == "land") == [1, 2]
    assert not any(v.in_air for v in link.vehicles.values())


def test_a_hover_over_an_edge_is_not_landed(tmp_path: Path) -> None:
    """A goal above a step's edge: the vehicle there keeps hovering (an Alert says why) and
    the other one lands; every goal was served and every vehicle is accounted for."""

    def step_under_t1(text: str) -> str:
        step = '[[world.obstacles]]\nkind = "box"\nmin_m = [-2.4, -1.0, -1.0]\n'
        step += "max_m = [-2.0, -0.2, -0.2]\n\n[planner]"
        text = text.replace("\n[planner]", "\n" + step, 1)
        return text.replace("position_m = [-2.2, -0.6, 1.2]", "position_m = [-2.0, -0.6, 1.2]")

    core, link, seen = _core(_hover("fly_2v2g.toml", tmp_path, step_under_t1))
    result = core.fly_until_done(10.0)
    at_t1 = next(a for a, r in core.runs.items() if r.goal is not None and r.goal.id == "T1")
    sysid = core.runs[at_t1].sysid
    assert result.outcome is Outcome.SUCCESS, result.reason
    assert (sysid, "land") not in link.sent and link.vehicles[sysid].in_air
    assert [s for s, w in link.sent if w == "land"] == [3 - sysid]
    assert any(isinstance(e, ev.Alert) and "stays hovering at T1" in e.message for e in seen)


def test_a_held_vehicle_over_another_is_not_released_into_its_landing() -> None:
    """Held at its goal with the landing next, a vehicle hovers 0.7 m above another held
    one: released, it would descend onto it (a crash seen in a resume flight), so the watch
    predicts the descent, not a vehicle standing still, and keeps it held."""
    core = FleetCore(load_mission(DATA / "fly_2v2g.toml"), ev.EventBus(), separation_watch=True)
    core.supervisor.period_s = 0.0
    link = _fleet(core.mission)
    core.attach(link, 1.0)
    core.plan()
    core.upload()
    core.go()
    (low, _), (high, _) = sorted(core.missions().items())
    lower, upper = core.runs[low], core.runs[high]
    mission = upper.mission
    assert mission is not None and mission.items[-1].command == MAV_CMD_NAV_LAND
    for run, z in ((lower, 0.3), (upper, 1.0)):
        v = link.vehicles[run.sysid]
        v.p_m, v.in_air, v.mode = (0.0, 0.0, z), True, "AUTO.LOITER"
    link.vehicles[upper.sysid].seq = len(mission.items) - 1  # the landing is next
    watch = core.separation.watch
    watch.held[high] = (low, time.time() - 5.0)
    watch.held[low] = (high, time.time() - 5.0)
    core.poll()
    assert high in watch.held, "released over another vehicle"


def test_a_vehicle_back_past_its_goal_counts_it_and_nobody_is_sent_onto_it() -> None:
    """Lost, it flew on unheard to its goal and is landing there when heard again: its goal
    counts reached, it lands on (not held in the air over its goal), and the vehicle the
    goal was re-assigned to is held instead of being sent onto it."""
    core, link, seen = _core("fly_3v2g.toml", watch=True)
    victim, sysid = _victim(core)
    mission = core.runs[victim].mission
    assert mission is not None
    core.poll_checks.append(_once(lambda: link.vehicles[sysid].in_air, lambda: link.silence(sysid)))

    def back_at_its_goal() -> None:
        v = link.vehicles[sysid]
        v.p_m, v.seq, v.mode = mission.goal_m, mission.land_seq, "AUTO.MISSION"
        link.speak(sysid)

    core.poll_checks.append(_once(lambda: bool(core.reassignments), back_at_its_goal))
    result = core.fly_until_done(10.0, reassign=True)
    taker = next(a for a, g in core.reassignments[0].new_assignment.items() if g == mission.goal)
    assert core.runs[victim].goal_reached and core.runs[taker].held
    assert (sysid, "hold") not in link.sent  # it landed on
    assert any(isinstance(e, ev.GoalReached) and e.agent == victim for e in seen)
    assert result.outcome is Outcome.SUCCESS, result.reason


def test_the_taker_of_a_lost_vehicle_s_goal_does_not_land_where_it_may_stand() -> None:
    """PX4 flies a mission on when its link is lost: the lost vehicle may have landed at its
    goal unheard. The vehicle that takes the goal reaches it, then is held there instead of
    descending onto it, and is left hovering at the end (said in an alert)."""
    core, link, seen = _core("fly_3v2g.toml", watch=True)
    victim, sysid = _victim(core)
    goal = core.runs[victim].goal
    assert goal is not None
    core.poll_checks.append(_once(lambda: link.vehicles[sysid].in_air, lambda: link.silence(sysid)))
    result = core.fly_until_done(10.0, reassign=True)
    taker = next(a for a, g in core.reassignments[0].new_assignment.items() if g == goal.id)
    run = core.runs[taker]
    assert run.goal_reached and run.held and not run.landed
    assert link.vehicles[run.sysid].in_air and (run.sysid, "hold") in link.sent
    alerts = [e.message for e in seen if isinstance(e, ev.Alert)]
    assert any(m.startswith(f"{taker} left hovering: {victim} (lost") for m in alerts), alerts
    assert result.outcome is Outcome.SERVED_WITH_LOSSES, result.reason
