"""Routes re-planned in the air, in-process: what :meth:`FleetCore.reroute` plans for vehicles
that hold where a loss found them. Their routes start where they hold (no take-off), cost and
end back on their own pads (not where they hold), and a vehicle left without goals still
gets its way home. On a fake fleet: the flying vehicles are held before the planning, one armed
on its pad is armed afresh, a vehicle that does not hold stops the re-routing, a failed
upload holds that vehicle and the goals are routed around it, and they fly on with their old
routes when re-routing fails; a resume after a kill during the pause lets them fly on. In the
air a wait is a hover the battery pays for. The flight itself is tested on sitl-sim in
``test_fly_reroute.py``."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from fake_link import FakeLink
from fly_support import DATA

from gcs.core import events as ev
from gcs.core import fleet_reroute
from gcs.core.checkpoint import restore, state_json
from gcs.core.fleet import FleetCore
from gcs.core.resume_progress import resume_paused_routes
from gcs.core.route_missions import plan_flown_routes, route_mission
from gcs.core.route_service import RouteService, Stop
from gcs.errors import PlanningError
from gcs.mission.items import MAV_CMD_NAV_LAND, MAV_CMD_NAV_TAKEOFF
from gcs.mission.spec import Mission, Vec3, load_mission
from gcs.planning.world import VoxelWorld
from gcs.routing.problem import RouteGoal, RouteVehicle, RoutingProblem, RoutingSolution
from gcs.routing.remaining import remaining_mission
from gcs.routing.solve import solve

ROUTES = DATA / "routes_3v9g.toml"
HELD: dict[str, Vec3] = {"A2": (-3.0, 2.0, 1.5), "A3": (3.0, 3.0, 1.5)}
"""Where A2 and A3 hold when A1 is lost: near the far side of the yard, 8 m from their pads."""


@pytest.fixture(scope="module")
def mission() -> Mission:
    return load_mission(ROUTES)


def _rest(mission: Mission, goals: tuple[str, ...]) -> tuple[Mission, dict[str, Vec3]]:
    rest = remaining_mission(mission, HELD, goals, 10.0, {}, airborne=("A2", "A3"))
    pads = {a.id: a.start_m for a in mission.agents}
    assert rest.airborne == {"A2", "A3"}
    assert rest.ends_m == {"A2": pads["A2"], "A3": pads["A3"]}
    return rest.mission, pads


def test_routes_from_the_air_start_where_they_hold_and_end_on_the_pads(
    mission: Mission,
) -> None:
    rest, pads = _rest(mission, ("P1", "P2", "P5"))
    ends = {a: pads[a] for a in HELD}
    world = VoxelWorld.from_spec(mission.world)
    planned = plan_flown_routes(
        rest, world, parked_m={"A1": (-6.0, 0.0, -1.0)}, ends_m=ends, airborne=HELD
    )
    served = sorted(g for rl in planned.schedule.routes.values() for g in rl.goal_waypoints)
    assert served == ["P1", "P2", "P5"]
    for aid, rl in planned.schedule.routes.items():
        legs = rl.legs
        assert legs.takeoff_z_m is None and legs.start_m == HELD[aid]
        pad = pads[aid]
        above = (pad[0], pad[1], pad[2] + mission.flight.takeoff_alt_m)
        assert legs.waypoints_m[-1] == above and legs.lands and legs.land_z_m == pad[2]
        rm = route_mission(rl, rest)
        commands = [it.command for it in rm.mission.items]
        assert MAV_CMD_NAV_TAKEOFF not in commands and commands[-1] == MAV_CMD_NAV_LAND
        assert rm.end.id == "home" and rm.end.position_m == above
        # the route's time counts the way back to the pad, not to where it held
        v = planned.plan.agents.index(aid)
        route = planned.plan.solution.routes[v]
        back_m = math.dist(rest.goals[route.goals[-1]].position_m, pad)
        speed = rest.agents[v].cruise_speed_mps or mission.flight.cruise_speed_mps
        assert (route.end_s - route.stops[-1].served_s) * speed >= back_m - 1.0


def test_an_airborne_vehicle_without_goals_flies_home_and_lands(mission: Mission) -> None:
    rest, pads = _rest(mission, ("P1",))  # one goal, two vehicles: one of them gets none
    world = VoxelWorld.from_spec(mission.world)
    ends = {a: pads[a] for a in HELD}
    planned = plan_flown_routes(rest, world, ends_m=ends, airborne=HELD)
    routes = planned.schedule.routes
    assert set(routes) == {"A2", "A3"}
    (idle,) = [a for a, rl in routes.items() if not rl.goal_waypoints]
    rm = route_mission(routes[idle], rest)
    pad = pads[idle]
    assert rm.stops == () and rm.end.id == "home"
    assert rm.mission.items[-1].command == MAV_CMD_NAV_LAND
    assert rm.end.position_m[:2] == pad[:2]


def _routes_core() -> tuple[FleetCore, FakeLink, list[ev.Event]]:
    """The routes mission planned, uploaded and flown one step on a fake fleet: A1, A2 and A3
    in the air on their routes."""
    mission = load_mission(ROUTES)
    bus = ev.EventBus()
    seen: list[ev.Event] = []
    bus.subscribe(seen.append)
    core = FleetCore(mission, bus, separation_watch=False)
    core.supervisor.period_s = 0.0
    link = FakeLink(
        mission.world.geo_origin, {i + 1: a.start_m for i, a in enumerate(mission.agents)}
    )
    core.poll_checks.append(link.step)
    core.attach(link, 1.0)
    core.plan_routes()
    core.upload()
    core.go()
    for _ in range(2):
        core.supervisor.poll()
    assert all(v.in_air for v in link.vehicles.values())
    return core, link, seen


def _modes_at_planning(
    core: FleetCore, link: FakeLink, monkeypatch: pytest.MonkeyPatch
) -> dict[int, str]:
    """Record each vehicle's mode when the re-routing plans (a wrapped plan_flown_routes)."""
    modes: dict[int, str] = {}
    real = fleet_reroute.plan_flown_routes

    def planning(*a: Any, **k: Any) -> Any:
        modes.update({s: v.mode for s, v in link.vehicles.items()})
        return real(*a, **k)

    monkeypatch.setattr(fleet_reroute, "plan_flown_routes", planning)
    return modes


def test_at_a_crash_the_flying_hold_and_one_armed_on_its_pad_is_armed_afresh(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    core, link, seen = _routes_core()
    link.crash(1)
    core.supervisor.poll()
    pad3 = link.vehicles[3]
    pad3.p_m, pad3.in_air = pad3.home_m, False  # A3 still waits on its pad, armed
    modes = _modes_at_planning(core, link, monkeypatch)
    link.sent.clear()
    dec = core.reroute("A1 crashed")
    assert dec is not None and set(dec.routes) == {"A2", "A3"}
    assert modes[2] == modes[3] == "AUTO.LOITER"  # both held while the routes were planned
    assert (1, "hold") not in link.sent  # the wreck is left alone
    said = [(s, w) for s, w in link.sent if w in ("disarm", "arm", "upload", "start")]
    a2 = [it.command for it in link.vehicles[2].items]
    assert MAV_CMD_NAV_TAKEOFF not in a2 and (2, "arm") not in said  # flies on from the air
    # A3 on the ground: its upload, disarmed and armed afresh, then started with a take-off
    assert said.index((3, "upload")) < said.index((3, "disarm")) < said.index((3, "arm"))
    assert said.index((3, "arm")) < said.index((3, "start"))
    assert max(said.index((s, "upload")) for s in (2, 3)) < min(
        said.index((s, "start")) for s in (2, 3)
    )  # every route uploaded before any starts
    assert MAV_CMD_NAV_TAKEOFF in [it.command for it in link.vehicles[3].items]
    rerouted = [e for e in seen if isinstance(e, ev.Rerouted)]
    assert len(rerouted) == 1 and rerouted[0].reason == "A1 crashed"


def test_a_vehicle_that_does_not_hold_stops_the_rerouting_in_the_air() -> None:
    core, link, seen = _routes_core()
    link.crash(1)
    core.supervisor.poll()
    link.deny["hold"] = "MAV_RESULT_DENIED"
    link.sent.clear()
    assert core.reroute("A1 crashed") is None
    assert not [w for _s, w in link.sent if w == "upload"]  # nothing new flown
    assert all(link.vehicles[s].mode == "AUTO.MISSION" for s in (2, 3))
    alerts = [e.message for e in seen if isinstance(e, ev.Alert)]
    assert "A1 crashed: A2, A3 did not hold: no re-routing in the air" in alerts


def test_a_failed_upload_holds_that_vehicle_and_routes_the_goals_around_it() -> None:
    core, link, seen = _routes_core()
    link.crash(1)
    core.supervisor.poll()
    link.refuse_uploads.add(2)
    dec = core.reroute("A1 crashed")
    assert dec is not None and set(dec.routes) == {"A3"}
    assert core.runs["A2"].held and link.vehicles[2].mode == "AUTO.LOITER"
    open_ = set(core.route_service.unserved())  # type: ignore[union-attr]
    assert open_ == set(dec.routes["A3"].goal_waypoints)  # A3 takes every goal left
    (rerouted,) = [e for e in seen if isinstance(e, ev.Rerouted)]
    assert rerouted.reason == "A1 crashed; upload to A2 failed"


def test_in_the_air_a_wait_is_a_hover_that_the_battery_pays() -> None:
    """On the ground a route waits for a late window on the pad; in the air it leaves at
    once and its endurance counts the hover, so a window beyond the battery is not served."""
    cost = np.array([[0.0, 10.0], [10.0, 0.0]])
    goal = RouteGoal("G1", earliest_s=300.0)

    def solved(airborne: bool) -> RoutingSolution:
        vehicle = RouteVehicle("A1", speed_mps=1.0, endurance_s=30.0, airborne=airborne)
        return solve(RoutingProblem((vehicle,), (goal,), cost), 0.5)

    on_pad = solved(False)
    (route,) = on_pad.routes
    assert route.goals == (0,) and route.depart_s == pytest.approx(290.0)
    in_air = solved(True)
    assert [u.goal for u in in_air.unserved] == [0] and not in_air.routes[0].stops


def test_goals_a_rerouting_left_out_stay_unserved() -> None:
    """A goal on a vehicle's old route that its new route does not hold is still open."""
    rs = RouteService(
        {
            "A1": (Stop("G1", 1, (0.0, 0.0, 1.0), 0.0, False),),
            "A2": (
                Stop("G2", 1, (1.0, 0.0, 1.0), 0.0, False),
                Stop("G3", 2, (2.0, 0.0, 1.0), 0.0, True),
            ),
        }
    )
    rs.assign("A2", (Stop("G1", 1, (0.0, 0.0, 1.0), 0.0, True),), since_wall_s=1.0)
    assert set(rs.unserved()) == {"G1", "G2", "G3"}


def test_when_rerouting_fails_the_paused_vehicles_fly_on(monkeypatch: pytest.MonkeyPatch) -> None:
    core, link, seen = _routes_core()
    link.crash(1)
    core.supervisor.poll()

    def fail(*_a: object, **_k: object) -> None:
        raise PlanningError("no path")

    monkeypatch.setattr(fleet_reroute, "plan_flown_routes", fail)
    link.sent.clear()
    assert core.reroute("A1 crashed") is None
    assert [w for s, w in link.sent if s == 2] == ["hold", "resume"]
    assert link.vehicles[2].mode == link.vehicles[3].mode == "AUTO.MISSION"
    alerts = [e.message for e in seen if isinstance(e, ev.Alert)]
    assert "A1 crashed: re-routing failed: no path" in alerts
    assert not core.reroutes


def test_a_resume_after_a_kill_during_the_pause_lets_the_held_fly_on() -> None:
    """Killed while A2 and A3 held for a re-routing: ``gcs fly --resume`` (its missions on
    board checked) resumes them with the routes they hold, instead of leaving them hovering
    until the time limit."""
    core, link, _seen = _routes_core()
    link.crash(1)
    core.supervisor.poll()
    for sysid in (2, 3):
        link.hold(sysid)
    state = state_json(core, "fly", {"urls": []})
    fresh = FleetCore(core.mission, separation_watch=False)
    restore(fresh, state)
    fresh.attach(link, 1.0)
    link.sent.clear()
    assert resume_paused_routes(fresh) == ["A2", "A3"]
    assert sorted(link.sent) == [(2, "resume"), (3, "resume")]
    assert link.vehicles[2].mode == link.vehicles[3].mode == "AUTO.MISSION"
    assert resume_paused_routes(fresh) == []  # flying again: nothing more to do
