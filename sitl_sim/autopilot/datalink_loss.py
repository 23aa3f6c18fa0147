"""Data-link-loss failsafe, PX4's way (commander side): no GCS HEARTBEAT for COM_DL_LOSS_T.

PX4 declares the ground-station link lost when no HEARTBEAT of a ground station
(MAV_TYPE_GCS) has arrived for ``COM_DL_LOSS_T`` seconds (default 10), and only once a
ground station was heard at all. An armed vehicle in the air then takes ``NAV_DLL_ACT``:
0 disabled (PX4's default), 1 hold (AUTO.LOITER), 2 return (AUTO.RTL), 3 land (AUTO.LAND);
PX4's 5 (terminate) and 6 (lockdown) are not simulated and refused as values. A vehicle that
hears a ground station again has its link back: it says so and obeys that ground station's
commands again (it stays in the failsafe mode until told otherwise, as in PX4).

The silence is measured on the wall clock, like COM_OF_LOSS_T of the offboard stream: ground
stations heartbeat at 1 Hz of wall time, whatever ``--speed`` the simulated time runs at.
"""

from __future__ import annotations

from sitl_sim.autopilot.commander import SEV_CRITICAL, SEV_INFO, Autopilot
from sitl_sim.autopilot.modes import FlightMode
from sitl_sim.autopilot.params import ParamStore

MAV_TYPE_GCS = 6
"""HEARTBEAT.type of a ground station (MAVLink's MAV_TYPE_GCS)."""
DLL_DISABLED, DLL_HOLD, DLL_RETURN, DLL_LAND = 0, 1, 2, 3
"""NAV_DLL_ACT values (PX4's numbering)."""
_ACTION_MODE = {DLL_HOLD: FlightMode.HOLD, DLL_RETURN: FlightMode.RTL, DLL_LAND: FlightMode.LAND}


class DatalinkLoss:
    """The data-link-loss failsafe of one vehicle: fed GCS heartbeats, checked every tick."""

    def __init__(self, autopilot: Autopilot, params: ParamStore) -> None:
        self.autopilot = autopilot
        self.params = params
        self.last_gcs_wall_s: float | None = None
        """Wall-clock (monotonic) time of the last ground-station HEARTBEAT (None: never)."""
        self.lost = False
        """True while the ground-station link counts as lost."""
        self.actions = 0
        """How many times the failsafe action was taken."""

    def heard(self, mav_type: int, wall_s: float) -> None:
        """A HEARTBEAT arrived: a ground station's keeps (or brings back) the link."""
        if mav_type != MAV_TYPE_GCS:
            return
        self.last_gcs_wall_s = wall_s
        if self.lost:
            self.lost = False
            self.autopilot.text(SEV_INFO, "Data link regained")

    def check(self, t: float, wall_s: float) -> None:
        """Declare the link lost after COM_DL_LOSS_T of silence, and take NAV_DLL_ACT once."""
        if self.lost or self.last_gcs_wall_s is None:
            return
        if wall_s - self.last_gcs_wall_s <= self.params.get("COM_DL_LOSS_T"):
            return
        self.lost = True
        ap = self.autopilot
        action = int(self.params.get("NAV_DLL_ACT"))
        mode = _ACTION_MODE.get(action)
        if mode is None or not ap.armed or not ap.in_air or ap.crashed:
            ap.text(SEV_CRITICAL, "Connection to ground station lost")
            return
        if ap.mode in (mode, FlightMode.LAND):  # already doing it (or landing anyway)
            ap.text(SEV_CRITICAL, "Connection to ground station lost")
            return
        ap.text(SEV_CRITICAL, f"Connection to ground station lost: failsafe {mode.label}")
        self.actions += 1
        if action == DLL_HOLD:
            ap.enter_hold(t)
        elif action == DLL_RETURN:
            ap.rtl(t)
        else:
            ap.land(t)
