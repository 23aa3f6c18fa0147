"""The typed outcome of a flight (gcs.core.outcome) from hand-made records, and the report's
clearance in the simulator's own crash geometry."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.core.mission_build import VehicleMission
from gcs.core.monitor import VehicleRun
from gcs.core.outcome import FlightResult, Outcome, judge
from gcs.mission.spec import Agent, Box, Goal, WorldSpec
from gcs.planning.body_clearance import body_clearance_m, ground_z_m
from gcs.planning.world import VoxelWorld
from sitl_sim.dynamics.crash_check import CrashChecker


def _run(agent: str, goal: str, *, reached: bool = True, landed: bool = True) -> VehicleRun:
    run = VehicleRun(Agent(agent, (0.0, 0.0, 0.0)), int(agent[1:]))
    run.goal = Goal(goal, (1.0, 0.0, 1.0))
    run.mission = VehicleMission(agent, goal, (), ((0.0, 0.0, 1.0), (1.0, 0.0, 1.0)), 1, (1, 0, 1))
    run.started_wall_s = 0.0
    run.goal_reached, run.landed = reached, landed
    return run


def test_every_vehicle_accounted_for_is_a_success() -> None:
    runs = [_run("A1", "T1"), _run("A2", "T2")]
    result = judge(runs, {"T1", "T2"}, [])
    assert result.outcome is Outcome.SUCCESS and result.outcome.exit_code == 0
    assert result.reason == "every assigned vehicle reached its goal and landed"
    served, reason = result  # the older (served, reason) shape still unpacks
    assert served is True and reason == result.reason


def test_a_crash_after_its_goal_was_served_is_served_with_losses() -> None:
    a1, a2 = _run("A1", "T1"), _run("A2", "T2", landed=False)
    a2.crashed, a2.crash_phase = True, "landing at T2"
    a2.note_statustext("Crash: body touched occupied voxel [31, 38, 6]")
    result = judge([a1, a2], {"T1", "T2"}, [])
    assert result.outcome is Outcome.SERVED_WITH_LOSSES and result.outcome.exit_code == 3
    assert result.reason == (
        "goals served, with losses: A2 crashed (landing at T2: body touched occupied voxel "
        "[31, 38, 6])"
    )
    assert [(x.agent, x.what) for x in result.losses] == [("A2", "crashed")]
    assert result.goals_served


def test_a_crash_whose_goal_a_spare_served_is_served_with_losses() -> None:
    a1 = _run("A1", "T1", reached=False, landed=False)
    a1.crashed = True
    spare = _run("A3", "T1")
    result = judge([a1, spare, _run("A2", "T2")], {"T1", "T2"}, ["A1 crashed"])
    assert result.outcome is Outcome.SERVED_WITH_LOSSES
    assert result.reason == "goals served, with losses: A1 crashed"


def test_a_crash_before_its_goal_without_re_assignment_fails() -> None:
    a1 = _run("A1", "T1", reached=False, landed=False)
    a1.crashed = True
    result = judge([a1, _run("A2", "T2")], {"T2"}, [])
    assert result.outcome is Outcome.FAILED and result.outcome.exit_code == 1
    assert result.reason == "vehicle(s) A1 crashed or were lost"
    assert not result.goals_served


def test_a_lost_vehicle_heard_again_and_landed_is_accounted_for() -> None:
    a1 = _run("A1", "T1", reached=False)
    a1.lost = a1.returned = a1.held = True
    a1.history.append(("T1", a1.mission))  # type: ignore[arg-type]
    a1.goal, a1.mission = None, None
    result = judge([a1, _run("A2", "T1"), _run("A3", "T2")], {"T1", "T2"}, ["A1 was lost"])
    assert result.outcome is Outcome.SUCCESS
    still_lost = _run("A1", "T1", reached=False, landed=False)
    still_lost.lost = True
    result = judge([still_lost, _run("A2", "T1")], {"T1"}, ["A1 was lost"])
    assert result.outcome is Outcome.SERVED_WITH_LOSSES
    assert result.reason == "goals served, with losses: A1 lost (no heartbeat)"


def test_a_timeout_or_a_held_vehicle_in_the_air_fails() -> None:
    runs = [_run("A1", "T1")]
    timed = judge(runs, {"T1"}, [], timed_out_s=1.5)
    assert timed.outcome is Outcome.FAILED and timed.timed_out
    assert timed.reason == "timed out after 1.5 s"
    up = judge(runs, {"T1"}, [], not_landed=["A2"], landing_patience_s=30.0)
    assert up.outcome is Outcome.FAILED and up.reason.endswith(
        "held vehicle(s) A2 did not land within 30 s"
    )


def test_outcome_values_are_report_json_words() -> None:
    assert [o.value for o in Outcome] == ["success", "served_with_losses", "failed"]
    assert FlightResult(Outcome.FAILED, "x").goals_served is False


def test_body_clearance_agrees_with_the_simulators_crash_check() -> None:
    """At or below 0 exactly where the simulator's crash check finds a touched voxel (its
    own ground rule included: standing on a roof is no contact), over random points."""
    spec = WorldSpec(
        (0.0, 0.0, 0.0), (4.0, 4.0, 2.4), 0.4,
        obstacles=(Box((1.6, 1.6, 0.0), (2.4, 2.4, 1.2)), Box((0.0, 3.2, 1.6), (4.0, 4.0, 2.4))),
    )  # fmt: skip
    world = VoxelWorld.from_spec(spec)
    radius = 0.15
    checker = CrashChecker(world, radius)
    rng = np.random.default_rng(7)
    points = rng.uniform((0.0, 0.0, 0.0), (4.0, 4.0, 2.4), size=(3000, 3))
    roof = np.array([[2.0, 2.0, 1.2 + radius], [2.0, 2.0, 1.35]])  # resting on the block
    points = np.vstack([points, roof])
    clear = body_clearance_m(world, points, radius)
    ground = ground_z_m(world, points)
    pairs = zip(points, ground, strict=True)
    touched = np.array([checker.touched_voxel(p, max(g, -1e9)) is not None for p, g in pairs])
    near_zero = np.abs(clear) < 1e-9
    assert np.array_equal((clear <= 0.0)[~near_zero], touched[~near_zero])
    assert touched.any() and (~touched).any()
    assert clear[-2] > 0 and clear[-1] > 0  # the roof under a vehicle is ground
    # next to the block's side, 0.1 m off its face: 0.1 - 0.15 < 0 (a side contact)
    assert body_clearance_m(world, np.array([[1.5, 2.0, 0.6]]), radius)[0] == pytest.approx(-0.05)


@pytest.mark.parametrize("k", [16, 1])
def test_centre_clearance_equals_the_nearest_non_ground_cube_over_a_city(
    k: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The grouped K-nearest search against every cube's exact distance (ground cubes under
    each point left out), over points in streets, over roofs and beside walls; with K = 1
    most points need the growing ball search."""
    from gcs.planning import body_clearance
    from gcs.planning.body_clearance import centre_clearance_m

    monkeypatch.setattr(body_clearance, "_NEAREST_K", k)
    from gcs.planning.citymap import generate_city

    world = generate_city((24, 24, 8), 1.0, seed=3, n_agents=2, n_goals=2).world
    occupied = np.argwhere(world.occupancy == 1)
    lo = np.asarray(world.origin_m) + occupied * world.resolution_m
    rng = np.random.default_rng(11)
    top = np.asarray(world.origin_m) + np.array(world.occupancy.shape) * world.resolution_m
    points = rng.uniform(world.origin_m, top, size=(1500, 3))
    got = centre_clearance_m(world, points)
    ground = ground_z_m(world, points)
    for p, g, c in zip(points, ground, got, strict=True):
        keep = lo[:, 2] + world.resolution_m > g + 1e-6
        gap = np.maximum(np.maximum(lo[keep] - p, 0.0), p - (lo[keep] + world.resolution_m))
        want = float(np.sqrt((gap * gap).sum(axis=1)).min()) if keep.any() else np.inf
        assert c == pytest.approx(want, abs=1e-12)
