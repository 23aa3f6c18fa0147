"""The simulator's MAVLink services see narrow views, not the whole vehicle: each is driven
here by a small fake of its view (sitl_sim.mavlink.views), in-process, and none of their
modules imports the Vehicle."""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs.frames import GeoOrigin
from gcs.mission.spec import FlightSpec
from sitl_sim.autopilot.battery_failsafe import BatteryFailsafe
from sitl_sim.autopilot.codes import LANDED_IN_AIR, LANDED_ON_GROUND
from sitl_sim.autopilot.modes import FlightMode
from sitl_sim.autopilot.params import ParamStore, default_definitions
from sitl_sim.dynamics.battery import Battery
from sitl_sim.dynamics.clock import Rates
from sitl_sim.mavlink import commands, telemetry
from sitl_sim.mavlink.failures import FAILURE_TYPE_OFF, FAILURE_UNIT_SYSTEM_MOTOR, VehicleFaults
from sitl_sim.mavlink.failures import FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL as LINK_UNIT
from sitl_sim.mavlink.impairment import ImpairedLink
from sitl_sim.mavlink.offboard_input import OffboardInput
from sitl_sim.mavlink.param_service import ParamService

SERVICES = [
    "commands",
    "telemetry",
    "failures",
    "param_service",
    "offboard_input",
    "signing",
    "views",
]
MAVLINK_DIR = Path(__file__).resolve().parents[1] / "sitl_sim" / "mavlink"


class FakeAutopilot:
    """The autopilot as the views show it: state, and commands that say they were called."""

    def __init__(self) -> None:
        self.armed = False
        self.crashed = False
        self.mode = FlightMode.HOLD
        self.prearm_ok = True
        self.flying = False
        self.landed_state = LANDED_ON_GROUND
        self.home_m = np.zeros(3)
        self.mission: list[Any] = []
        self.mission_finished = False
        self.current_seq = 0
        self.calls: list[tuple[str, Any]] = []
        self.setpoints: list[tuple[Any, Any]] = []

    @property
    def in_air(self) -> bool:
        return self.landed_state != LANDED_ON_GROUND

    def ground_here_m(self) -> float:
        return 0.0

    def arm(self, t: float) -> int:
        self.calls.append(("arm", t))
        self.armed = True
        return 0

    def disarm(self, t: float, force: bool) -> int:
        self.calls.append(("disarm", force))
        self.armed = False
        return 0

    def takeoff(self, t: float, alt_world_z: float | None) -> int:
        self.calls.append(("takeoff", alt_world_z))
        return 0

    def land(self, t: float) -> int:
        return 0

    def rtl(self, t: float) -> int:
        return 0

    def set_mode(self, t: float, wall: float, mode: FlightMode) -> int:
        self.calls.append(("set_mode", mode))
        return 0

    def start_mission(self, t: float, first: int) -> int:
        return 0

    def set_current(self, t: float, seq: int) -> bool:
        return True

    def reposition(self, t: float, point_m: Any) -> int:
        return 0

    def offboard_setpoint(self, wall: float, pos_m: Any, vel_mps: Any) -> None:
        self.setpoints.append((pos_m, vel_mps))


class FakeVehicle:
    """Just what the views name (no endpoint, no socket, no plant)."""

    def __init__(self) -> None:
        self.mav = mavlink2.MAVLink(None, srcSystem=3, srcComponent=1)
        self.autopilot = FakeAutopilot()
        self.params = ParamStore(default_definitions(3, FlightSpec()))
        self.origin = GeoOrigin(47.0, 8.0, 400.0)
        self.x = np.zeros(8)
        self.rates_rps = np.zeros(2)
        self.position_error_m = np.zeros(3)
        self.time_boot_ms = 1000
        self.armed_time_s = 0.0
        self.battery = Battery()
        self.battery_failsafe = BatteryFailsafe(self.autopilot, self.params)  # type: ignore[arg-type]
        self.sysid = 3
        self.scheduler = telemetry.StreamScheduler(Rates())
        self.faults = VehicleFaults(self)
        self.packet_filter: Any = None
        self.sent: list[Any] = []
        self.after_ack: list[Any] = []
        self.texts: list[str] = []
        self.log: list[str] = []
        self.crashed_with: str | None = None

    def send(self, msg: Any) -> None:
        self.sent.append(msg)

    def send_after_ack(self, msg: Any) -> None:
        self.after_ack.append(msg)

    def statustext(self, severity: int, text: str) -> None:
        self.texts.append(text)

    def record(self, event: str, **fields: Any) -> None:
        self.log.append(event)

    def crash(self, t: float, what: str, other_sysid: int | None = None) -> None:
        self.crashed_with = what


def _cmd(command: int, *params: float) -> commands.Command:
    full = (tuple(params) + (0.0,) * 7)[:7]
    return commands.Command(command, full, None)  # type: ignore[arg-type]


@pytest.mark.parametrize("module", SERVICES)
def test_no_service_imports_the_vehicle(module: str) -> None:
    tree = ast.parse((MAVLINK_DIR / f"{module}.py").read_text())
    imported = {
        node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom) and node.module
    }
    assert "sitl_sim.mavlink.vehicle" not in imported


def test_telemetry_is_built_from_its_view() -> None:
    v = FakeVehicle()
    v.autopilot.crashed, v.autopilot.mode = True, FlightMode.MISSION
    hb = telemetry.BUILDERS[telemetry.MSG_HEARTBEAT](v)
    assert hb.system_status == mavlink2.MAV_STATE_EMERGENCY
    assert hb.custom_mode == FlightMode.MISSION.custom_mode
    v.x[0:3] = (10.0, 20.0, 5.0)  # world ENU: east, north, up
    local = telemetry.BUILDERS[mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED](v)
    assert (local.x, local.y, local.z) == (20.0, 10.0, -5.0)
    v.battery.drain(v.params.get("BAT_ENDURANCE_S") / 2, v.params.get("BAT_ENDURANCE_S"), 1.0)
    assert telemetry.BUILDERS[mavlink2.MAVLINK_MSG_ID_SYS_STATUS](v).battery_remaining == 50
    status = telemetry.BUILDERS[mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS](v)
    assert status.battery_remaining == 50 and status.current_battery == 1000  # 10 A in a hover
    assert status.charge_state == mavlink2.MAV_BATTERY_CHARGE_STATE_OK
    v.autopilot.mission, v.autopilot.armed = [object(), object()], True
    current = telemetry.BUILDERS[telemetry.MSG_MISSION_CURRENT](v)
    assert (current.total, current.mission_state) == (2, mavlink2.MISSION_STATE_ACTIVE)


def test_commands_run_on_their_view() -> None:
    v = FakeVehicle()
    assert commands.handle(v, _cmd(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0), 2.0, 0.0) == 0
    assert v.autopilot.calls == [("arm", 2.0)]
    hb_interval = _cmd(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, telemetry.MSG_HEARTBEAT, 1e5)
    assert commands.handle(v, hb_interval, 2.0, 0.0) == mavlink2.MAV_RESULT_DENIED
    request = _cmd(mavlink2.MAV_CMD_REQUEST_MESSAGE, telemetry.MSG_HOME_POSITION)
    assert commands.handle(v, request, 2.0, 0.0) == mavlink2.MAV_RESULT_ACCEPTED
    assert [m.get_type() for m in v.after_ack] == ["HOME_POSITION"]
    assert commands.handle(v, _cmd(31999), 2.0, 0.0) == mavlink2.MAV_RESULT_UNSUPPORTED
    mode = _cmd(mavlink2.MAV_CMD_DO_SET_MODE, 1, 4, 4)  # custom, AUTO, MISSION
    assert commands.handle(v, mode, 2.0, 0.0) == 0
    assert v.autopilot.calls[-1] == ("set_mode", FlightMode.MISSION)


def test_failures_touch_only_their_view() -> None:
    v = FakeVehicle()
    v.params.set(v.params.index_of["SYS_FAILURE_EN"], 1.0)
    inject = _cmd(mavlink2.MAV_CMD_INJECT_FAILURE, LINK_UNIT, FAILURE_TYPE_OFF)
    assert commands.handle(v, inject, 1.0, 0.0) == mavlink2.MAV_RESULT_ACCEPTED
    v.faults.poll(1.0, 0.0)  # after the ACK: the link is muted through the packet filter
    assert isinstance(v.packet_filter, ImpairedLink) and v.packet_filter.muted
    v.autopilot.armed = True
    assert v.faults.inject(2.0, FAILURE_UNIT_SYSTEM_MOTOR, FAILURE_TYPE_OFF, 0, "test") == 0
    assert ("disarm", True) in v.autopilot.calls  # on the ground: disarmed at once
    v.autopilot.landed_state, v.x[2], v.x[5] = LANDED_IN_AIR, 0.0, -3.0
    v.faults.after_step(3.0)
    v.faults.after_step(3.05)  # falling at 3 m/s onto the ground
    assert v.crashed_with is not None and "motor failure" in v.crashed_with


def test_parameters_and_offboard_see_only_their_parts() -> None:
    v = FakeVehicle()
    params = ParamService(v.params, v)
    msg = mavlink2.MAVLink_param_set_message(3, 1, b"NAV_ACC_RAD", 1e9, 9)
    params.on_set(msg, 0.0, 0.0)
    assert v.texts and v.texts[-1].startswith("Param refused")
    assert v.sent[-1].get_type() == "PARAM_VALUE"  # the kept value is echoed
    offboard = OffboardInput(v.autopilot, v.origin, v)
    local = mavlink2.MAVLink_set_position_target_local_ned_message(
        0, 3, 1, mavlink2.MAV_FRAME_LOCAL_NED, 0b111111000, 1.0, 2.0, -3.0, *[0.0] * 8
    )
    offboard.on_local(local, 0.0, 0.0)
    pos, vel = v.autopilot.setpoints[-1]
    assert vel is None and list(pos) == [2.0, 1.0, 3.0]
    bad = mavlink2.MAVLink_set_position_target_local_ned_message(
        0, 3, 1, mavlink2.MAV_FRAME_BODY_NED, 0b111111000, 1.0, 2.0, -3.0, *[0.0] * 8
    )
    offboard.on_local(bad, 0.0, 10.0)
    assert offboard.refused_setpoints == 1 and len(v.autopilot.setpoints) == 1
