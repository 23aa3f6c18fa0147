"""Vehicle parameters: PX4-like names, typed, bounded, with MAVLink's bytewise INT32 encoding.

PARAM_VALUE carries every value in a float field; INT32 parameters are encoded bytewise
(the int's 4 bytes reinterpreted as a float, what AUTOPILOT_VERSION's
PARAM_ENCODE_BYTEWISE capability promises), REAL32 ones as themselves.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from gcs.mission.spec import FlightSpec
from sitl_sim.nmpc.model import PAPER_QDU, PAPER_QU, PAPER_QX

MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9
PARAM_ID_LEN = 16


@dataclass(frozen=True)
class ParamDef:
    """One parameter's name, type, bounds and default."""

    name: str
    default: float
    lo: float
    hi: float
    is_int: bool = False
    read_only: bool = False

    @property
    def mav_type(self) -> int:
        """MAV_PARAM_TYPE of the parameter."""
        return MAV_PARAM_TYPE_INT32 if self.is_int else MAV_PARAM_TYPE_REAL32


def encode_value(value: float, is_int: bool) -> float:
    """The float PARAM_VALUE.param_value carries (bytewise for INT32)."""
    if is_int:
        return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
    return float(value)


def decode_value(raw: float, param_type: int) -> float:
    """A PARAM_SET value back to the number it stands for."""
    if param_type in (1, 2, 3, 4, 5, 6):  # UINT8 .. INT32: bytewise
        return float(struct.unpack("<i", struct.pack("<f", raw))[0])
    return float(raw)


DEFAULT_ENDURANCE_S = 3600.0
"""BAT_ENDURANCE_S of a vehicle whose mission gives no endurance_s, s."""


def default_definitions(
    sysid: int, flight: FlightSpec, endurance_s: float = DEFAULT_ENDURANCE_S
) -> list[ParamDef]:
    """The parameter table: PX4 names where PX4 has one, NMPC_* for the paper's weights;
    ``endurance_s``: hover time of a full battery (BAT_ENDURANCE_S)."""
    defs = [
        ParamDef("MAV_SYS_ID", sysid, 1, 255, is_int=True, read_only=True),
        ParamDef("MAV_TYPE", 2, 0, 255, is_int=True, read_only=True),
        ParamDef("SYS_AUTOSTART", 10016, 0, 1e6, is_int=True, read_only=True),
        ParamDef("NAV_ACC_RAD", flight.acceptance_radius_m, 0.05, 200.0),
        ParamDef("MPC_XY_CRUISE", flight.cruise_speed_mps, 0.1, 20.0),
        ParamDef("MPC_TKO_SPEED", 1.0, 0.1, 5.0),
        ParamDef("MPC_LAND_SPEED", 0.7, 0.1, 3.0),
        ParamDef("MPC_ACC_HOR", 1.0, 0.1, 10.0),
        ParamDef("MIS_TAKEOFF_ALT", flight.takeoff_alt_m, 0.2, 100.0),
        ParamDef("RTL_RETURN_ALT", flight.takeoff_alt_m, 0.0, 100.0),
        ParamDef("COM_OF_LOSS_T", 1.0, 0.1, 60.0),
        ParamDef("COM_DISARM_LAND", 2.0, -1.0, 20.0),
        ParamDef("COM_DISARM_PRFLT", 10.0, -1.0, 1000.0),
        ParamDef("SIM_BODY_RAD", flight.body_radius_m, 0.01, 5.0),
        ParamDef("BAT_ENDURANCE_S", endurance_s, 10.0, 1e6),
        # low-battery failsafe (sitl_sim.autopilot.battery_failsafe): PX4's thresholds;
        # COM_LOW_BAT_ACT 0 warn, 1 return, 2 land, 3 return then land (PX4's default is 0)
        ParamDef("BAT_LOW_THR", 0.15, 0.12, 0.5),
        ParamDef("BAT_CRIT_THR", 0.07, 0.05, 0.5),
        ParamDef("BAT_EMERGEN_THR", 0.05, 0.03, 0.5),
        ParamDef("COM_LOW_BAT_ACT", 3, 0, 3, is_int=True),
        ParamDef("SYS_FAILURE_EN", 0, 0, 1, is_int=True),  # MAV_CMD_INJECT_FAILURE allowed
        # data-link-loss failsafe (sitl_sim.autopilot.datalink_loss): PX4's defaults, 0 = disabled;
        # 1 hold, 2 return, 3 land (PX4's 5 terminate and 6 lockdown are not simulated)
        ParamDef("NAV_DLL_ACT", 0, 0, 3, is_int=True),
        ParamDef("COM_DL_LOSS_T", 10.0, 5.0, 300.0),
        # geofence at the world bounds (sitl_sim.autopilot.fence_guard): PX4's GF_ACTION values and
        # default (0 none, 1 warning, 2 hold, 3 return, 4 terminate, 5 land), GF_PREDICT on
        ParamDef("GF_ACTION", 2, 0, 5, is_int=True),
        ParamDef("GF_PREDICT", 1, 0, 1, is_int=True),
        # onboard collision avoidance (sitl_sim.process.avoidance): off by default (existing
        # flights stay as they were); distance between centres, neighbour horizon and radius
        ParamDef("CA_ENABLE", 0, 0, 1, is_int=True),
        ParamDef("CA_DIST_M", flight.separation_m, 0.05, 50.0),
        ParamDef("CA_HORIZON_S", 1.0, 0.05, 1.0),
        ParamDef("CA_RADIUS_M", 5.0, 0.5, 100.0),
    ]
    for prefix, values in (("NMPC_QX", PAPER_QX), ("NMPC_QU", PAPER_QU), ("NMPC_QDU", PAPER_QDU)):
        defs.extend(ParamDef(f"{prefix}{i}", v, 0.0, 1e6) for i, v in enumerate(values))
    return defs


class ParamStore:
    """Current values by name, in a fixed index order."""

    def __init__(self, definitions: list[ParamDef]) -> None:
        self.defs = list(definitions)
        self.index_of = {d.name: i for i, d in enumerate(self.defs)}
        self.values = [float(d.default) for d in self.defs]
        self.version = 0
        """Bumped on every change, so consumers can cache derived values."""

    def __len__(self) -> int:
        return len(self.defs)

    def get(self, name: str) -> float:
        """Current value of a parameter (KeyError if unknown)."""
        return self.values[self.index_of[name]]

    def lookup(self, name: str, index: int) -> int | None:
        """Index of a PARAM_REQUEST_READ target: by index when >= 0, else by name."""
        if index >= 0:
            return index if index < len(self.defs) else None
        return self.index_of.get(name)

    def set(self, index: int, value: float) -> str | None:
        """Set a value; returns why it was refused, or None when it was stored."""
        d = self.defs[index]
        if d.read_only:
            return f"{d.name} is read-only"
        if not math.isfinite(value):
            return f"{d.name}: value must be finite"
        if d.is_int:
            value = float(round(value))
        if not d.lo <= value <= d.hi:
            return f"{d.name}: {value:g} outside [{d.lo:g}, {d.hi:g}]"
        if self.values[index] != value:
            self.values[index] = value
            self.version += 1
        return None

    def wire(self, index: int) -> tuple[bytes, float, int]:
        """(param_id, encoded value, MAV_PARAM_TYPE) for PARAM_VALUE."""
        d = self.defs[index]
        return d.name.encode("ascii"), encode_value(self.values[index], d.is_int), d.mav_type


def param_name(raw: bytes | str) -> str:
    """PARAM_*.param_id (NUL-padded, up to 16 chars) as a str."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.split("\x00", 1)[0][:PARAM_ID_LEN]
