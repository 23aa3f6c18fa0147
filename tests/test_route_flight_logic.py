"""The pure pieces of flying routes, in-process: which goals a vehicle's samples show served
(gcs.core.route_service), the routes' deconfliction by start delays on a head-on case
(gcs.routing.route_deconflict), the mission left after a loss (gcs.routing.remaining), the
uploadable mission of a route and the seqs of its stops (gcs.core.route_missions), and the
outcome rules of routes missions (gcs.core.outcome.judge)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from gcs.core.mission_build import mission_from_items
from gcs.core.outcome import Outcome, judge
from gcs.core.route_missions import planned_route_legs, route_mission
from gcs.core.route_service import RouteService, Stop
from gcs.mission.items import MAV_CMD_NAV_LAND, MAV_CMD_NAV_WAYPOINT
from gcs.mission.spec import Mission, load_mission
from gcs.planning.deconflict.predict import FlightLegs
from gcs.planning.world import VoxelWorld
from gcs.routing.mission_plan import plan_routes
from gcs.routing.remaining import remaining_mission
from gcs.routing.route_deconflict import deconflict_routes
from gcs.routing.route_legs import RouteLegs
from gcs.track import TrackSample

ROUTES = Path(__file__).resolve().parent / "data" / "routes_3v9g.toml"


def sample(t_s: float, p: tuple[float, float, float], seq: int) -> TrackSample:
    return TrackSample(t_wall_s=100.0 + t_s, t_boot_s=50.0 + t_s, p_world_m=p, mission_seq=seq)


def test_a_goal_is_served_when_the_vehicle_was_near_it_and_moved_on() -> None:
    stops = (
        Stop("P1", seq=2, p_world_m=(0.0, 0.0, 1.0), hold_s=1.0, last=False),
        Stop("P2", seq=3, p_world_m=(5.0, 0.0, 1.0), hold_s=2.0, last=True),
    )
    rs = RouteService({"A1": stops})
    assert rs.unserved() == ("P1", "P2")
    # before the go: not read; far from P1 at its seq, then on to seq 3: not served
    assert rs.update("A1", [sample(-1.0, (0.0, 0.0, 1.0), 3)], 100.0, 0.4) == []
    assert rs.update("A1", [sample(0.0, (3.0, 0.0, 1.0), 2)], 100.0, 0.4) == []
    assert rs.update("A1", [sample(0.5, (3.0, 0.0, 1.0), 3)], 100.0, 0.4) == []
    assert "P1" not in rs.served
    rs = RouteService({"A1": stops})
    rs.update("A1", [sample(0.0, (3.0, 0.0, 1.0), 2), sample(2.0, (0.1, 0.0, 1.0), 2)], 100, 0.4)
    assert rs.served == {}
    (ev1,) = rs.update("A1", [sample(3.5, (0.5, 0.0, 1.0), 3)], 100.0, 0.4)
    assert (ev1.goal, ev1.agent, ev1.t_served_s) == ("P1", "A1", 3.5)
    assert ev1.distance_m == pytest.approx(0.1)
    # the last stop (a hover) is served after its hold near it, not before
    assert rs.update("A1", [sample(6.0, (5.0, 0.0, 1.0), 3)], 100.0, 0.4) == []
    assert rs.update("A1", [sample(7.0, (5.0, 0.2, 1.0), 3)], 100.0, 0.4) == []
    (ev2,) = rs.update("A1", [sample(8.0, (5.0, 0.1, 1.0), 3)], 100.0, 0.4)
    assert (ev2.goal, ev2.t_served_s) == ("P2", 8.0) and rs.unserved() == ()


def test_a_new_route_keeps_what_was_served_and_counts_from_the_go() -> None:
    rs = RouteService({"A1": (Stop("P1", 1, (0.0, 0.0, 1.0), 0.0, False),)})
    rs.update("A1", [sample(0.0, (9.0, 9.0, 1.0), 0)], 100.0, 0.4)
    rs.assign("A1", (Stop("P7", 1, (1.0, 0.0, 1.0), 0.0, False),), since_wall_s=110.0)
    old = [sample(9.0, (1.0, 0.0, 1.0), 1), sample(9.5, (1.0, 0.0, 1.0), 2)]  # before upload
    assert rs.update("A1", old, 100.0, 0.4) == []
    new = [sample(12.0, (1.0, 0.0, 1.0), 1), sample(13.0, (1.0, 0.0, 1.0), 2)]
    (ev,) = rs.update("A1", new, 100.0, 0.4)
    assert (ev.goal, ev.t_served_s) == ("P7", 13.0)
    assert rs.planned_for == {"P1": "A1"} and rs.mission_time_s("A1", 60.0) == 10.0
    # another vehicle takes P1 (A1 was lost): it leaves A1's route, stays unserved
    rs.assign("A2", (Stop("P1", 1, (0.0, 0.0, 1.0), 0.0, False),), since_wall_s=120.0)
    assert rs.route("A1") == ("P7",) and rs.route("A2") == ("P1",)
    assert rs.unserved() == ("P1",)
    # the route each flew: what it served, then its latest route (P1 left A1 unserved)
    assert rs.given("A1") == ("P7",) and rs.given("A2") == ("P1",)
    rs.assign("A1", (Stop("P8", 1, (2.0, 0.0, 1.0), 0.0, False),), since_wall_s=130.0)
    assert rs.given("A1") == ("P7", "P8")


def test_the_route_watch_survives_a_checkpoint_and_counts_stops_passed_unwatched() -> None:
    """What ``gcs fly --resume`` of a routes run rebuilds from state.json: the served goals,
    the stops and the watch in progress; then a stop whose waypoint the vehicle left while
    nobody watched counts served (the autopilot leaves a waypoint only after its hold)."""
    import json

    stops = (
        Stop("P1", 2, (0.0, 0.0, 1.0), 1.0, False),
        Stop("P2", 3, (5.0, 0.0, 1.0), 1.0, False),
        Stop("P3", 4, (9.0, 0.0, 1.0), 1.0, True),
    )
    rs = RouteService({"A1": stops, "A2": ()})
    rs.update("A1", [sample(0.0, (0.1, 0.0, 1.0), 2), sample(2.0, (0.5, 0.0, 1.0), 3)], 100, 0.4)
    rs.update("A1", [sample(3.0, (4.9, 0.0, 1.0), 3)], 100.0, 0.4)
    rs.assign("A2", (Stop("P9", 1, (1.0, 1.0, 1.0), 0.0, True),), since_wall_s=105.0)
    assert list(rs.served) == ["P1"]
    data = json.loads(json.dumps(rs.to_json(lambda t: t + 1000.0)))  # monotonic -> unix
    back = RouteService.from_json(data, lambda t: t - 1000.0)
    assert back.served == rs.served and back.planned_for == rs.planned_for
    assert back.route("A1") == ("P1", "P2", "P3") and back.given("A2") == ("P9",)
    assert back.unserved() == ("P2", "P3", "P9")
    # the watch went on: P2 was near (seq 3) before the checkpoint; moving on serves it
    (ev,) = back.update("A1", [sample(5.0, (6.0, 0.0, 1.0), 4)], 100.0, 0.4)
    assert (ev.goal, ev.t_served_s, ev.distance_m) == ("P2", 5.0, pytest.approx(0.1))
    # A2's new route is read from its upload on (105 + 1000 - 1000), not before
    assert back.update("A2", [sample(4.0, (1.0, 1.0, 1.0), 1)], 100.0, 0.4) == []
    # nobody watched while A1 went on to seq 5 (past P3, a hover's last stop: not past it)
    assert back.passed_unwatched("A1", 4, 80.0) == []
    rs2 = RouteService({"A1": stops})
    rs2.update("A1", [sample(0.0, (9.0, 9.0, 1.0), 1)], 100.0, 0.4)
    assert rs2.passed_unwatched("A1", 4, 70.0) == ["P1", "P2"]
    assert rs2.served["P2"].t_served_s == 20.0 and rs2.served_by("A1") == ("P1", "P2")
    assert rs2.unserved() == ("P3",)


def head_on(mission: Mission) -> dict[str, RouteLegs]:
    """A1 and A2 fly the same street (y = -4) in opposite directions at the same time."""
    west, east = (-6.0, -4.0, 1.5), (0.0, -4.0, 1.5)
    a1, a2 = mission.agents[0], mission.agents[1]

    def legs(agent: str, start: tuple[float, float, float], points: tuple) -> RouteLegs:
        fl = FlightLegs(agent, start, points, 1.0, 0.0, True, 0.0, (1.0, 1.0), 2.0)
        return RouteLegs(fl, {f"{agent}-a": 0, f"{agent}-b": 1})

    return {"A1": legs("A1", a1.start_m, (west, east)), "A2": legs("A2", a2.start_m, (east, west))}


def test_head_on_routes_are_separated_by_a_start_delay() -> None:
    mission = load_mission(ROUTES)
    routes = head_on(mission)
    dec = deconflict_routes(routes, mission)
    assert {(c.a, c.b) for c in dec.conflicts_before} == {("A1", "A2")}
    assert dec.unresolved == () and dec.predicted_min_separation_m >= mission.flight.separation_m
    assert max(dec.added_delay_s.values()) > 0 and min(dec.added_delay_s.values()) == 0
    delayed = max(dec.added_delay_s, key=lambda a: dec.added_delay_s[a])
    assert dec.routes[delayed].legs.start_delay_s == dec.added_delay_s[delayed]
    off = deconflict_routes(routes, mission, enabled=False)  # the feature off: left as is
    assert off.unresolved == off.conflicts_before != () and set(off.added_delay_s.values()) == {0}
    assert off.predicted_min_separation_m < mission.flight.separation_m
    # a wreck standing in the street is an obstacle for both
    wreck = deconflict_routes(routes, mission, parked_m={"W": (-3.0, -4.0, 1.5)})
    assert {"W"} <= {c.a for c in wreck.unresolved} | {c.b for c in wreck.unresolved}


def test_the_remaining_mission_starts_where_the_vehicles_stand_with_their_battery() -> None:
    mission = load_mission(ROUTES)
    goals = tuple(
        dataclasses.replace(g, earliest_s=40.0, latest_s=90.0) if g.id == "P2" else
        dataclasses.replace(g, latest_s=20.0) if g.id == "P3" else g
        for g in mission.goals
    )  # fmt: skip
    agents = tuple(dataclasses.replace(a, endurance_s=300.0) for a in mission.agents)
    mission = dataclasses.replace(mission, goals=goals, agents=agents)
    rest = remaining_mission(
        mission, {"A2": (1.0, -6.0, 0.0)}, ["P1", "P2", "P3"], elapsed_s=30.0,
        endurance_left_s={"A2": 275.0},
    )  # fmt: skip
    assert [a.id for a in rest.mission.agents] == ["A2"]
    assert rest.mission.agents[0].start_m == (1.0, -6.0, 0.0)
    # the reserve (0.2 of a full 300 s) is kept from what is left, once
    assert rest.mission.agents[0].endurance_s == 275.0 - 60.0
    assert rest.mission.flight.battery_reserve == 0.0
    endless = remaining_mission(load_mission(ROUTES), {"A1": (0.0, 0.0, 0.0)}, ["P1"], 0.0, {})
    assert endless.mission.agents[0].endurance_s == float("inf")  # no endurance_s: no limit
    assert [g.id for g in rest.mission.goals] == ["P1", "P2"] and rest.too_late == ("P3",)
    p2 = rest.mission.goals[1]
    assert (p2.earliest_s, p2.latest_s) == (10.0, 60.0)
    plan = plan_routes(rest.mission, world=VoxelWorld.from_spec(rest.mission.world))
    assert not plan.solution.unserved and len(plan.solution.routes[0].stops) == 2


def test_a_route_mission_holds_at_each_stop_and_lands_home() -> None:
    mission = load_mission(ROUTES)
    world = VoxelWorld.from_spec(mission.world)
    plan = plan_routes(mission, world=world)
    legs = planned_route_legs(plan, mission, world)
    seen = set()
    for rl in legs.values():
        rm = route_mission(rl, mission)
        items = rm.mission.items
        assert rm.end.id == "home" and items[-1].command == MAV_CMD_NAV_LAND
        # read back from its items (a resume does): every item where the built one is, the
        # ones without a position (DO_CHANGE_SPEED, a pad wait) where the vehicle is then
        agent = next(a for a in mission.agents if a.id == rl.legs.agent)
        back = mission_from_items(agent.id, "home", items, mission.world.geo_origin,
                                  agent.start_m[2])  # fmt: skip
        assert np.allclose(back.route_m, rm.mission.route_m, atol=0.02), back.route_m  # 1e-7 deg
        assert back.goal_seq == rm.mission.goal_seq
        for stop in rm.stops:
            it = items[stop.seq]
            assert it.command == MAV_CMD_NAV_WAYPOINT and it.params[0] == stop.hold_s > 0
            assert not stop.last
            seen.add(stop.goal)
    assert seen == {g.id for g in mission.goals}


def test_routes_outcomes_are_judged_by_the_goals_served() -> None:
    from gcs.core.monitor import VehicleRun

    mission = load_mission(ROUTES)
    runs = [VehicleRun(a, i + 1) for i, a in enumerate(mission.agents)]
    assert judge(runs, set(), [], unserved=()).outcome is Outcome.SUCCESS
    failed = judge(runs, set(), [], unserved=("P3",))
    assert failed.outcome is Outcome.FAILED and failed.reason == "goal(s) not served: P3"


def test_a_hold_waits_for_earliest_s_from_the_earliest_possible_arrival() -> None:
    from gcs.planning.deconflict.predict import predict
    from gcs.planning.deconflict.profile import VehicleProfile
    from gcs.routing.route_legs import timed_holds

    mission = load_mission(ROUTES)
    a1 = mission.agents[0]
    points = ((-6.0, 0.0, 1.5), (-6.0, 6.0, 1.5))
    legs = FlightLegs("A1", a1.start_m, points, 1.0, 0.0, True, 0.0, (0.0, 0.0), 2.0)
    timed = timed_holds(legs, [(0, 0.0, 1.0), (1, 30.0, 2.0)], mission.flight)
    assert timed.holds_s[0] == 1.0  # no window: the service only
    # the second stop: flown at once it would be reached long before 30 s; served from 30 s
    prof = VehicleProfile.from_flight(mission.flight)
    arrive = predict(dataclasses.replace(legs, holds_s=(1.0, 0.0)), prof).waypoint_times_s[2]
    assert arrive < 20.0 and timed.holds_s[1] > 30.0 - arrive + 2.0  # waits more than predicted
    late = predict(timed, prof).waypoint_times_s[2] + timed.holds_s[1] - 2.0
    assert late >= 30.0  # even the predicted (slower) flight starts the service after 30 s
    assert timed_holds(legs, [(0, 0.0, 1.0), (1, 0.0, 2.0)], mission.flight).holds_s == (1.0, 2.0)


def test_a_one_to_one_plan_after_routes_forgets_the_routes() -> None:
    """The console may plan routes, then open a one-to-one mission of the same fleet: its
    flight must not be watched nor judged as the old routes."""
    from gcs.core.fleet import FleetCore
    from gcs.core.route_missions import plan_flown_routes
    from gcs.planning.plan import plan_mission

    mission = load_mission(ROUTES)
    core = FleetCore(mission)
    planned = plan_flown_routes(mission, core.world())
    core.set_routes(planned.plan, planned.schedule)
    assert core.route_service is not None and core.routes_end_s > 0
    one = dataclasses.replace(
        mission, planner=dataclasses.replace(mission.planner, assignment="one-to-one")
    )
    core.mission = one
    core.set_plan(plan_mission(one, allow_partial=True))
    assert core.route_service is None and core.route_plan is None and core.routes_end_s == 0
    assert {r.goal.id for r in core.runs.values() if r.goal} <= {g.id for g in one.goals}


def test_a_spare_without_a_route_counts_its_times_from_the_go() -> None:
    """A vehicle with an empty first route is watched from the go too: goals a re-routing
    gives it are timed from the flight's go, like everyone's."""
    from gcs.core.fleet import FleetCore
    from gcs.core.route_missions import plan_flown_routes

    mission = load_mission(ROUTES)
    core = FleetCore(mission)
    planned = plan_flown_routes(mission, core.world())
    spare = dataclasses.replace(
        planned.schedule, routes={a: r for a, r in planned.schedule.routes.items() if a != "A3"}
    )
    core.set_routes(planned.plan, spare)
    rs = core.route_service
    assert rs is not None and rs.route("A3") == ()
    rs.update("A3", [sample(0.0, (0.0, -6.5, 0.0), 0)], 100.0, 0.4)  # on its pad at the go
    assert rs.mission_time_s("A3", 80.0) == 30.0
    rs.assign("A3", (Stop("P1", 2, (-6.0, 6.0, 1.5), 0.0, False),), since_wall_s=130.0)
    flown = [sample(31.0, (-6.0, 6.0, 1.5), 2), sample(32.0, (-6.0, 6.0, 1.5), 3)]
    (ev,) = rs.update("A3", flown, 100.0, 0.4)
    assert (ev.agent, ev.goal, ev.t_served_s) == ("A3", "P1", 32.0)  # not 1 s (from the upload)
