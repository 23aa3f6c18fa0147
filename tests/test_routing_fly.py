"""A route flown by the simulator's autopilot, in-process (its PX4-like AUTO.MISSION, the NMPC
and the plant in lockstep): the route's mission takes off, visits its goals in order, holds
service_s at each, comes back and lands on its pad."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gcs.core.mission_build import mission_from_legs
from gcs.mission.spec import load_mission
from gcs.routing.mission_plan import plan_routes
from gcs.routing.route_legs import route_legs
from sitl_sim.autopilot.commander import Autopilot
from sitl_sim.autopilot.mission_items import MissionItem as SimItem
from sitl_sim.autopilot.params import ParamStore, default_definitions
from sitl_sim.dynamics.clock import Rates
from sitl_sim.dynamics.ground import GroundModel

MISSION = """\
[world]
bounds_min_m = [0.0, 0.0, 0.0]
bounds_max_m = [6.0, 6.0, 2.4]
resolution_m = 0.4
[planner]
assignment = "routes"
time_limit_s = 0.3
[flight]
cruise_speed_mps = 1.0
[[agents]]
id = "A1"
start_m = [0.6, 0.6, 0.0]
[[goals]]
id = "G1"
position_m = [4.6, 1.0, 1.0]
service_s = 3.0
[[goals]]
id = "G2"
position_m = [1.0, 4.6, 1.0]
service_s = 2.0
[[goals]]
id = "G3"
position_m = [4.6, 4.6, 1.4]
service_s = 2.0
"""


def test_a_route_is_flown_goal_by_goal_with_its_holds(tmp_path: Path) -> None:
    from sitl_sim.dynamics.plant import Plant
    from sitl_sim.nmpc import make_solver

    path = tmp_path / "route.toml"
    path.write_text(MISSION)
    mission = load_mission(path)
    plan = plan_routes(mission)
    (route,) = plan.solution.routes
    assert len(route.stops) == 3
    rl = route_legs(plan, mission, "A1", land_z_m=0.0)
    assert rl is not None
    geo = mission.world.geo_origin
    vm = mission_from_legs(rl.legs, "G3", geo)
    items = [
        SimItem(
            i.seq, i.frame, i.command, int(i.current), int(i.autocontinue), *i.params,
            i.lat_e7, i.lon_e7, i.alt_m,
        )
        for i in vm.items
    ]  # fmt: skip
    start = np.array(mission.agents[0].start_m)
    store = ParamStore(default_definitions(1, mission.flight))
    ap = Autopilot(store, geo, start, GroundModel(0.0, [tuple(start)]))
    ap.solver_ready = True
    ap.set_mission(0.0, items)
    assert ap.start_mission(0.0, 0) == 0 and ap.arm(0.0) == 0
    solver, plant, rates = make_solver(), Plant(rate_hz=100.0), Rates()
    x, u = np.zeros(8), np.zeros(3)
    x[0:3] = start
    track: list[tuple[float, np.ndarray]] = []
    predicted_end_s = route.end_s + 30.0
    t = 0.0
    for k in range(int(predicted_end_s / rates.tick_s)):
        t = k * rates.tick_s
        ref = ap.control(t, 0.0, x, 20, rates.tick_s)
        u = solver.solve(x, u, ref) if ref is not None else np.zeros(3)
        for _ in range(rates.substeps):
            x = plant.step(x[None, :], u[None, :], 0.0)[0]
        ap.after_step(t + rates.tick_s, x, 0.0)
        ap.events.clear()
        track.append((t, x[0:3].copy()))
        if k > 100 and not ap.armed:
            break
    assert not ap.armed, "the route's mission should end landed and disarmed"
    times = np.array([s for s, _ in track])
    pos = np.array([p for _, p in track])
    radius = mission.flight.acceptance_radius_m
    first_near = []
    for stop in route.stops:
        goal = mission.goals[stop.goal]
        near = np.linalg.norm(pos - np.array(goal.position_m), axis=1) <= radius + 0.1
        assert near.any(), f"{goal.id} never reached"
        k0 = int(np.argmax(near))
        k1 = k0 + int(np.argmin(near[k0:])) if not near[k0:].all() else len(near) - 1
        assert times[k1] - times[k0] >= goal.service_s - 0.2, f"{goal.id} not held"
        first_near.append(times[k0])
    assert first_near == sorted(first_near)  # in the route's order
    assert np.linalg.norm(pos[-1, :2] - start[:2]) < 0.5  # landed back on its pad
    assert pos[-1, 2] < 0.1
