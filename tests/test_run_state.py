"""A vehicle run's state: two enums with explicit transitions (gcs.core.run_state), and the
booleans of VehicleRun as views of them (hand values, no I/O)."""

from __future__ import annotations

import pytest

from gcs.core.monitor import VehicleRun
from gcs.core.run_state import PHASE_MOVES, IllegalTransition, Phase, Standing
from gcs.mission.spec import Agent


def _run() -> VehicleRun:
    return VehicleRun(Agent("A1", (0.0, 0.0, 0.0)), 1)


def test_a_flight_walks_the_phase_table() -> None:
    run = _run()
    assert run.phase is Phase.PENDING and not (run.airborne or run.goal_reached or run.landed)
    run.airborne = True
    run.goal_reached = True
    assert run.phase is Phase.AT_GOAL
    run.landed = True
    assert run.phase is Phase.LANDED_AT_GOAL and not run.airborne and run.goal_reached


def test_illegal_phase_moves_raise() -> None:
    run = _run()
    run.goal_reached, run.landed = True, True
    with pytest.raises(IllegalTransition, match="LANDED_AT_GOAL cannot become LANDED_SHORT"):
        run.goal_reached = False  # un-reaching a goal: only a new mission starts again
    with pytest.raises(IllegalTransition):
        run.phase = Phase.EN_ROUTE
    assert run.phase is Phase.LANDED_AT_GOAL
    assert run.phase.new_mission() is Phase.PENDING
    run.phase = Phase.PENDING  # what take_mission does (a re-used vehicle)


def test_every_move_of_the_table_is_allowed_and_nothing_else() -> None:
    for old in Phase:
        for new in Phase:
            allowed = new is old or new in PHASE_MOVES[old]
            try:
                old.check_move(new)
                ok = True
            except IllegalTransition:
                ok = False
            assert ok == allowed, (old, new)


def test_standing_marks_are_never_taken_back() -> None:
    run = _run()
    run.lost = True
    run.returned = True
    run.held = True
    assert run.standing == Standing.LOST | Standing.RETURNED | Standing.HELD
    with pytest.raises(IllegalTransition, match="lose HELD"):
        run.held = False
    with pytest.raises(IllegalTransition, match="only after it was lost"):
        _run().returned = True
    run.crashed = True
    assert run.crashed and run.lost and run.finished


def test_a_recorded_state_is_restored_as_it_was() -> None:
    run = _run()
    run.restore_state(Phase.LANDED_SHORT, Standing.HELD)
    assert run.landed and run.held and not run.goal_reached
    run.goal_reached = True  # a resume found the goal was passed meanwhile
    assert run.phase is Phase.LANDED_AT_GOAL
