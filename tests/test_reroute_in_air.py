"""Routes re-planned in the air, in-process: what :meth:`FleetCore.reroute` plans for vehicles
that hold where a loss found them. Their routes start where they hold (no take-off), cost and
end back on their own pads (not where they hold), and a vehicle left without goals still
gets its way home. On a fake fleet: the flying vehicles are held before the planning, one armed
on its pad is armed afresh (or stays there without goals), and they fly on with their old
routes when re-routing fails. The flight itself is tested on sitl-sim in
``test_fly_reroute.py``."""

from __future__ import annotations

import math

import pytest
from fake_link import FakeLink
from fly_support import DATA

from gcs.core import events as ev
from gcs.core import fleet_reroute
from gcs.core.fleet import FleetCore
from gcs.core.route_missions import plan_flown_routes, route_mission
from gcs.errors import PlanningError
from gcs.mission.items import MAV_CMD_NAV_LAND, MAV_CMD_NAV_TAKEOFF
from gcs.mission.spec import Mission, Vec3, load_mission
from gcs.planning.world import VoxelWorld
from gcs.routing.remaining import remaining_mission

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


def test_at_a_loss_the_flying_hold_and_one_armed_on_its_pad_is_armed_afresh() -> None:
    core, link, seen = _routes_core()
    link.crash(1)
    core.supervisor.poll()
    pad3 = link.vehicles[3]
    pad3.p_m, pad3.in_air = pad3.home_m, False  # A3 still waits on its pad, armed
    link.sent.clear()
    dec = core.reroute("A1 crashed")
    assert dec is not None and set(dec.routes) <= {"A2", "A3"}
    said = [(s, w) for s, w in link.sent if w in ("hold", "disarm", "arm", "upload", "start")]
    assert said[:2] == [(2, "hold"), (3, "hold")]  # both paused before the planning
    assert (1, "hold") not in link.sent  # the wreck is left alone
    a2 = [it.command for it in link.vehicles[2].items]
    assert "A2" in dec.routes and MAV_CMD_NAV_TAKEOFF not in a2 and (2, "arm") not in said
    if "A3" in dec.routes:  # on the ground: disarmed and armed afresh, then a take-off
        assert said.index((3, "disarm")) < said.index((3, "arm")) < said.index((3, "start"))
        assert link.vehicles[3].items[0].command != MAV_CMD_NAV_LAND
    else:  # no goal for it: it stays on its pad, disarmed, and the flight no longer waits
        assert (3, "disarm") in said and not core.runs["A3"].assigned
    rerouted = [e for e in seen if isinstance(e, ev.Rerouted)]
    assert len(rerouted) == 1 and rerouted[0].reason == "A1 crashed"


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
