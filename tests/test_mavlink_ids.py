"""The MAVLink ids the pure core writes by hand (gcs.mission.items, used by sitl_sim too) are
pymavlink's: a typo here would upload the wrong command to every vehicle."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mavlink2

import gcs.errors as errors
import gcs.mission.items as ids
import sitl_sim.autopilot.mission_items as sim_ids

NAMES = [n for n in dir(ids) if n.startswith(("MAV_CMD_", "MAV_FRAME_"))]


def test_the_pure_core_names_some_ids() -> None:
    assert len(NAMES) >= 10


@pytest.mark.parametrize("name", NAMES)
def test_each_id_is_pymavlinks(name: str) -> None:
    assert getattr(ids, name) == getattr(mavlink2, name), name


@pytest.mark.parametrize(
    "name", [n for n in dir(sim_ids) if n.startswith(("MAV_CMD_", "MAV_MISSION_"))]
)
def test_the_simulators_ids_are_pymavlinks(name: str) -> None:
    assert getattr(sim_ids, name) == getattr(mavlink2, name), name


@pytest.mark.parametrize("name", [n for n in dir(errors) if n.startswith("MAV_RESULT_")])
def test_the_cores_mav_results_are_pymavlinks(name: str) -> None:
    assert getattr(errors, name) == getattr(mavlink2, name), name
