"""The MAVLink and PX4 vocabulary the simulator's pure autopilot writes by hand (stdlib only:
``sitl_sim.autopilot.modes`` and ``sitl_sim.autopilot.codes``) is pymavlink's: a wrong mode
encoding would show every vehicle in the wrong mode to every ground station, a wrong
MAV_RESULT would turn a refusal into an acceptance. The MAVLink services (sitl_sim/mavlink)
take their ids from pymavlink itself."""

from __future__ import annotations

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

import sitl_sim.autopilot.codes as codes
import sitl_sim.autopilot.datalink_loss as datalink_loss
import sitl_sim.autopilot.mission_items as mission_items
import sitl_sim.autopilot.modes as modes
import sitl_sim.autopilot.params as params
import sitl_sim.mavlink.mission_protocol as mission_protocol
from sitl_sim.autopilot.modes import FlightMode, base_mode, decode_custom_mode

MAIN = [n for n in dir(modes) if n.startswith("MAIN_")]
SUB = [n for n in dir(modes) if n.startswith("SUB_AUTO_")]
PX4_NAMES = {
    FlightMode.TAKEOFF: "TAKEOFF",
    FlightMode.HOLD: "LOITER",
    FlightMode.MISSION: "MISSION",
    FlightMode.RTL: "RTL",
    FlightMode.LAND: "LAND",
    FlightMode.OFFBOARD: "OFFBOARD",
}
FLAGS = {
    "BASE_MODE_CUSTOM_MODE_ENABLED": "MAV_MODE_FLAG_CUSTOM_MODE_ENABLED",
    "BASE_MODE_STABILIZE_ENABLED": "MAV_MODE_FLAG_STABILIZE_ENABLED",
    "BASE_MODE_GUIDED_ENABLED": "MAV_MODE_FLAG_GUIDED_ENABLED",
    "BASE_MODE_AUTO_ENABLED": "MAV_MODE_FLAG_AUTO_ENABLED",
    "BASE_MODE_SAFETY_ARMED": "MAV_MODE_FLAG_SAFETY_ARMED",
}
CODE_PREFIXES = {
    "MAV_RESULT_": "MAV_RESULT_",
    "LANDED_": "MAV_LANDED_STATE_",
    "SEV_": "MAV_SEVERITY_",
}
CODES = [
    (name, theirs + name[len(prefix) :])
    for name in dir(codes)
    for prefix, theirs in CODE_PREFIXES.items()
    if name.startswith(prefix)
]


OTHERS = [
    (params, "MAV_PARAM_TYPE_INT32", "MAV_PARAM_TYPE_INT32"),
    (params, "MAV_PARAM_TYPE_REAL32", "MAV_PARAM_TYPE_REAL32"),
    (datalink_loss, "MAV_TYPE_GCS", "MAV_TYPE_GCS"),
    (mission_items, "MISSION_TYPE_MISSION", "MAV_MISSION_TYPE_MISSION"),
    (mission_items, "MISSION_TYPE_FENCE", "MAV_MISSION_TYPE_FENCE"),
    (mission_items, "MISSION_TYPE_RALLY", "MAV_MISSION_TYPE_RALLY"),
    (mission_protocol, "MISSION_TYPE_ALL", "MAV_MISSION_TYPE_ALL"),
]


def test_the_modules_name_enough_ids() -> None:
    assert len(MAIN) >= 7 and len(SUB) >= 6 and len(CODES) >= 13


@pytest.mark.parametrize(("module", "name", "theirs"), OTHERS, ids=[o[1] for o in OTHERS])
def test_the_other_pure_ids_are_mavlinks(module: object, name: str, theirs: str) -> None:
    assert getattr(module, name) == getattr(mavlink2, theirs)


@pytest.mark.parametrize("name", MAIN)
def test_each_main_mode_is_px4s(name: str) -> None:
    assert getattr(modes, name) == getattr(mavutil, "PX4_CUSTOM_MAIN_MODE_" + name[5:]), name


@pytest.mark.parametrize("name", SUB)
def test_each_auto_sub_mode_is_px4s(name: str) -> None:
    assert getattr(modes, name) == getattr(mavutil, "PX4_CUSTOM_SUB_MODE_" + name[4:]), name


@pytest.mark.parametrize("mode", list(FlightMode), ids=lambda m: m.name)
def test_each_flight_mode_reads_back_in_pymavlink(mode: FlightMode) -> None:
    for armed in (False, True):
        shown = mavutil.interpret_px4_mode(base_mode(armed, mode), mode.custom_mode)
        assert shown == PX4_NAMES[mode]
    assert (
        mavutil.px4_map[PX4_NAMES[mode]][1:] == mode.value == decode_custom_mode(mode.custom_mode)
    )


@pytest.mark.parametrize(("name", "theirs"), FLAGS.items())
def test_each_base_mode_flag_is_mavlinks(name: str, theirs: str) -> None:
    assert getattr(modes, name) == getattr(mavlink2, theirs)


@pytest.mark.parametrize(("name", "theirs"), CODES)
def test_each_code_is_mavlinks(name: str, theirs: str) -> None:
    assert getattr(codes, name) == getattr(mavlink2, theirs), (name, theirs)
