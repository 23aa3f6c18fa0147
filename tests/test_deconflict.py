"""Deconfliction in-process: the profile contract, prediction, conflicts and resolution
(door, crossing, head-on in a corridor, swap), each shown to conflict without it."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from deconflict_support import deconflict_forced, write_mission

from gcs.core.mission_build import build_vehicle_mission
from gcs.mission.items import MAV_CMD_NAV_DELAY, MAV_CMD_NAV_LAND, MAV_CMD_NAV_TAKEOFF
from gcs.mission.spec import FlightSpec, load_mission
from gcs.planning.deconflict.conflicts import find_conflicts, min_separation_m, sample
from gcs.planning.deconflict.predict import FlightLegs, predict
from gcs.planning.deconflict.profile import VehicleProfile
from gcs.planning.plan import plan_mission

ROOT = Path(__file__).resolve().parents[1]
PROFILE = VehicleProfile()


def test_profile_is_the_simulators_defaults() -> None:
    from sitl_sim.autopilot import flight_tasks, guidance, land_detector
    from sitl_sim.autopilot.params import ParamStore, default_definitions

    flight = FlightSpec()
    params = ParamStore(default_definitions(1, flight))
    prof = VehicleProfile.from_flight(flight)
    assert prof.takeoff_speed_mps == params.get("MPC_TKO_SPEED")
    assert prof.land_speed_mps == params.get("MPC_LAND_SPEED")
    assert prof.accel_mps2 == params.get("MPC_ACC_HOR")
    assert prof.cruise_speed_mps == params.get("MPC_XY_CRUISE")
    assert prof.acceptance_radius_m == params.get("NAV_ACC_RAD")
    assert prof.takeoff_alt_m == params.get("MIS_TAKEOFF_ALT")
    assert prof.body_radius_m == params.get("SIM_BODY_RAD")
    assert prof.min_takeoff_height_m == flight_tasks.MIN_TAKEOFF_HEIGHT_M
    assert prof.land_xy_radius_m == flight_tasks.LAND_XY_RADIUS_M
    assert prof.land_below_ground_m == guidance.LAND_TARGET_BELOW_GROUND_M
    assert prof.land_detect_s == land_detector.LAND_DETECT_TIME_S


def _legs(**kw: object) -> FlightLegs:
    base = FlightLegs("A1", (0.0, 0.0, 0.0), ((10.0, 0.0, 1.0),), takeoff_z_m=1.0, land_z_m=0.0)
    return dataclasses.replace(base, **kw)  # type: ignore[arg-type]


def test_prediction_follows_the_trapezoid_and_the_schedule() -> None:
    tr = predict(_legs(), PROFILE)
    takeoff_s, goal_s = tr.waypoint_times_s
    # climb 1 m at 1 m/s, 1 m/s^2 (a triangle of 2 s), done 0.4 m short, 0.05 s lag
    assert takeoff_s == pytest.approx(2.0 - math.sqrt(2 * 0.4) + 0.05, abs=0.01)
    # 10 m leg: accelerate 1 s, cruise, reached 0.4 m before the end
    leg_s = goal_s - takeoff_s
    assert 9.0 < leg_s < 10.5
    assert tr.at(np.array([goal_s]))[0][0] == pytest.approx(9.6, abs=0.25)
    landed = tr.at(np.array([tr.end_s + 1.0]))[0]
    assert landed[2] == pytest.approx(0.0) and landed[0] == pytest.approx(10.0, abs=0.15)
    late = predict(_legs(start_delay_s=4.0), PROFILE)
    assert np.allclose(np.array(late.waypoint_times_s) - 4.0, tr.waypoint_times_s)
    assert np.allclose(late.at(np.array([3.9]))[0], (0.0, 0.0, 0.0))
    held = predict(_legs(waypoints_m=((5.0, 0.0, 1.0), (10.0, 0.0, 1.0)), holds_s=(3.0,)), PROFILE)
    unheld = predict(_legs(waypoints_m=((5.0, 0.0, 1.0), (10.0, 0.0, 1.0))), PROFILE)
    # 3 s of hold, less the 0.35 m the next leg no longer starts short of the waypoint
    assert held.end_s - unheld.end_s == pytest.approx(3.0 - 0.35, abs=0.1)
    hover = predict(_legs(lands=False), PROFILE)
    assert np.allclose(hover.at(np.array([hover.end_s + 5.0]))[0], (10.0, 0.0, 1.0))


def test_mission_items_carry_the_schedule() -> None:
    mission = load_mission(ROOT / "missions" / "paper_4uav.toml")
    plan = plan_mission(mission, deconflict=False)
    path = dataclasses.replace(plan.paths["A1"], start_delay_s=2.5)
    a1, t = mission.agents[0], {g.id: g for g in mission.goals}[path.goal]
    geo = mission.world.geo_origin
    vm = build_vehicle_mission(path, a1.start_m, t.position_m, mission.flight, geo)
    assert vm.items[0].command == MAV_CMD_NAV_DELAY and vm.items[0].params[0] == 2.5
    assert vm.items[1].command == MAV_CMD_NAV_TAKEOFF and vm.items[-1].command == MAV_CMD_NAV_LAND
    hover = dataclasses.replace(mission.flight, at_goal="hover")
    vm = build_vehicle_mission(plan.paths["A1"], a1.start_m, t.position_m, hover, geo)
    assert vm.items[0].command == MAV_CMD_NAV_TAKEOFF
    assert vm.items[-1].command != MAV_CMD_NAV_LAND and vm.goal_seq == len(vm.items) - 1


def test_head_on_legs_conflict_and_a_time_shift_is_in_the_margin() -> None:
    a = _legs()
    b = _legs(agent="A2", start_m=(10.0, 0.0, 0.0), waypoints_m=((0.0, 0.0, 1.0),))
    s = sample([predict(a, PROFILE), predict(b, PROFILE)], 30.0, 0.1)
    assert min_separation_m(s) < 0.2
    assert [(c.a, c.b) for c in find_conflicts(s, 1.0)] == [("A1", "A2")]
    # crossing at right angles, A2 through the crossing 1.6 s after A1: clear when exact
    # (about 1.1 m), not when each may be 0.6 s early or late
    c = _legs(agent="A2", start_m=(5.0, -5.0, 0.0), waypoints_m=((5.0, 5.0, 1.0),))
    t = np.arange(0.0, 30.0, 0.01)
    t1 = t[np.argmax(predict(a, PROFILE).at(t)[:, 0] >= 5.0)]
    t2 = t[np.argmax(predict(c, PROFILE).at(t)[:, 1] >= 0.0)]
    late = predict(dataclasses.replace(c, start_delay_s=float(t1 - t2) + 1.6), PROFILE)
    s = sample([predict(a, PROFILE), late], 40.0, 0.1)
    assert 1.0 < min_separation_m(s) < 1.3
    assert find_conflicts(s, 1.0, margin_s=0.0) == []
    assert find_conflicts(s, 1.0, margin_s=0.6) != []


def _check_resolved(dec_on: object, dec_off: object, sep: float = 1.0) -> None:
    on, off = dec_on, dec_off
    assert off.conflicts_before and off.unresolved  # type: ignore[attr-defined]
    assert off.predicted_min_separation_m < sep  # type: ignore[attr-defined]
    assert on.conflicts_before and not on.unresolved  # type: ignore[attr-defined]
    assert on.predicted_min_separation_m >= sep - 1e-3  # type: ignore[attr-defined]
    for c in on.conflicts_json():  # type: ignore[attr-defined]
        assert c["resolved_by"], c
    for a, sched in on.schedule.items():  # type: ignore[attr-defined]
        # the path flown is the one timed: take-off, its inner waypoints, the goal
        assert len(sched.waypoint_times_s) == len(on.paths[a].waypoints_m)  # type: ignore[attr-defined]
        assert on.paths[a].start_delay_s == sched.start_delay_s  # type: ignore[attr-defined]


@pytest.mark.parametrize("name", ["door_6uav", "crossing_6uav"])
def test_door_and_crossing_missions_are_deconflicted(name: str) -> None:
    mission = load_mission(ROOT / "missions" / f"{name}.toml")
    on = plan_mission(mission).deconfliction
    off = plan_mission(mission, deconflict=False).deconfliction
    _check_resolved(on, off)
    assert on is not None and on.elapsed_s < 1.0
    assert any(s.start_delay_s > 0 for s in on.schedule.values())


def test_head_on_in_a_corridor(tmp_path: Path) -> None:
    # a 1.2 m corridor between two rooms: no passing inside, one must wait
    walls = [((-3.0, -4.0, -1.0), (3.0, -0.6, 2.2)), ((-3.0, 0.6, -1.0), (3.0, 4.0, 2.2))]
    path = write_mission(
        tmp_path / "corridor.toml",
        ((-7.2, -4.0, -1.0), (7.2, 4.0, 2.2)),
        walls,
        starts=[(-6.0, -1.5, 0.0), (6.0, 1.5, 0.0)],
        goals=[(6.0, -1.5, 1.0), (-6.0, 1.5, 1.0)],
    )
    mission = load_mission(path)
    pairs = [("A1", "T1"), ("A2", "T2")]
    _check_resolved(
        deconflict_forced(mission, pairs), deconflict_forced(mission, pairs, enabled=False)
    )


def test_two_vehicles_swapping_places(tmp_path: Path) -> None:
    path = write_mission(
        tmp_path / "swap.toml",
        ((-6.0, -4.0, -1.0), (6.0, 4.0, 2.2)),
        [],
        starts=[(-3.0, 0.0, 0.0), (3.0, 0.0, 0.0)],
        goals=[(3.0, 0.0, 1.0), (-3.0, 0.0, 1.0)],
    )
    mission = load_mission(path)
    pairs = [("A1", "T1"), ("A2", "T2")]
    on = deconflict_forced(mission, pairs)
    _check_resolved(on, deconflict_forced(mission, pairs, enabled=False))
    assert any(c.replanned for c in on.changes)  # timing alone cannot swap them


def test_32_vehicles_through_four_doors_deconflict_completely(tmp_path: Path) -> None:
    # how fast is bench/deconflict.py's job (a wall-clock bound here fails on a busy machine)
    # 32 vehicles in two rows cross a wall through four 2 m doors to goals on the other side
    doors_y = (-6.0, -2.0, 2.0, 6.0)
    edges = [-8.4, *(y + d for y in doors_y for d in (-1.0, 1.0)), 8.4]
    walls = [((-0.2, edges[k], -1.0), (0.2, edges[k + 1], 2.2)) for k in range(0, len(edges), 2)]
    starts = [(-7.0 - (i % 2), -7.5 + (i // 2), 0.0) for i in range(32)]
    # goals 1.3 m apart: a landing ends up to 0.1 m off its point
    goals = [(3.0 + 1.3 * (i % 4), -5.2 + 1.3 * (i // 4), 1.0) for i in range(32)]
    path = write_mission(
        tmp_path / "rows.toml", ((-8.4, -8.4, -1.0), (8.4, 8.4, 2.2)), walls, starts, goals
    )
    mission = load_mission(path)
    dec = plan_mission(mission, full_matrix=False).deconfliction
    assert dec is not None and len(dec.conflicts_before) > 10
    assert not dec.unresolved and dec.predicted_min_separation_m >= 1.0 - 1e-3


def test_equal_cost_assignments_prefer_the_smaller_sum_of_squares() -> None:
    # CAPT's rule (issue 11): both matrices tie between the diagonal and the crossing pairs
    # (4 = 4); the chosen one has the smaller sum of squared costs, whichever it is
    from gcs.planning.assign import solve_assignment

    diagonal = np.array([[2.0, 1.0], [3.0, 2.0]])  # squares: 8 (diagonal) vs 10
    crossing = np.array([[1.0, 2.0], [2.0, 3.0]])  # squares: 10 (diagonal) vs 8
    assert solve_assignment(diagonal, capt_ties=True).pairs == ((0, 0), (1, 1))
    assert solve_assignment(crossing, capt_ties=True).pairs == ((0, 1), (1, 0))
    for costs in (diagonal, crossing):
        assert solve_assignment(costs, capt_ties=True).total_cost == 4.0


def test_a_pad_below_the_goals_ground_is_predicted_on_the_pad() -> None:
    # a vehicle on a street pad (z 0) landing on a 7 m roof: while it waits its start delay
    # and while it climbs it is where it is, not lifted towards the roof
    legs = FlightLegs(
        "A1", (0.0, 0.0, 0.0), ((0.0, 0.0, 9.0), (3.0, 0.0, 9.0)), 1.0, 7.0, start_delay_s=10.0
    )
    tr = predict(legs, VehicleProfile())
    waiting = tr.at(np.array([0.0, 5.0, 9.9]))
    assert np.allclose(waiting, 0.0), waiting
    climbing = tr.at(np.array([10.0 + 0.05 + 2.0]))[0]
    assert climbing[2] < 3.0, climbing  # about 1 m/s from the pad
    assert abs(tr.at(np.array([tr.end_s + 1.0]))[0][2] - 7.0) < 1e-6  # landed on the roof


def test_a_vehicle_at_rest_is_passed_with_the_error_budget(tmp_path: Path) -> None:
    # A2 comes to rest (hovers) at T2 first; A1's straight line to T1 passes T2 1.05 m away:
    # that keeps separation_m but not the budget of a vehicle at rest ending off its point,
    # so one of them waits and the pair keeps separation_m + rest_margin_m meanwhile
    margin = VehicleProfile().rest_margin_m
    path = write_mission(
        tmp_path / "m.toml", ((-6.0, -4.0, -1.0), (8.0, 4.0, 2.2)), [],
        [(-5.0, 0.0, 0.0), (1.0, 2.6, 0.0)], [(6.0, 0.0, 1.0), (1.0, 1.05, 1.0)],
        flight='at_goal = "hover"',
    )  # fmt: skip
    mission = load_mission(path)
    dec = deconflict_forced(mission, [("A1", "T1"), ("A2", "T2")])
    assert not dec.unresolved
    a1, a2 = dec.trajectories["A1"], dec.trajectories["A2"]
    t = np.arange(0.0, max(a1.end_s, a2.end_s) + 2.0, 0.05)
    d = np.linalg.norm(a1.at(t) - a2.at(t), axis=1)
    a2_resting = t > a2.end_s
    a1_moving = (t >= a1.start_s) & (t <= a1.end_s)
    both = a2_resting & a1_moving
    assert not both.any() or d[both].min() >= 1.0 + margin - 0.01, d[both].min()
    undone = deconflict_forced(mission, [("A1", "T1"), ("A2", "T2")], enabled=False)
    assert undone.conflicts_before  # the bare plan passes the resting A2 too close
