"""The reference profile of a vehicle: how it flies a mission in time (gcs <-> sitl-sim).

This is the contract between the ground station's prediction
(:mod:`gcs.planning.deconflict.predict`) and the simulator's AUTO.MISSION
(``sitl_sim/autopilot/navigator.py``, ``flight_tasks.py``, ``guidance.py``, ``reference.py``):
the simulator's parameters default to these values (``tests/test_deconflict_predict.py``
checks the table of ``sitl_sim/autopilot/params.py`` against it) and a flown sitl-sim
mission is compared with the prediction (``tests/test_deconflict_sim.py``).

How sitl-sim flies a mission (what the prediction models):

- NAV_DELAY on the ground: the vehicle waits on its pad, motors idle, for param1 seconds.
- NAV_TAKEOFF: a vertical climb at ``takeoff_speed_mps`` (MPC_TKO_SPEED) to the take-off
  height; done once the vehicle is within ``acceptance_radius_m`` of it.
- NAV_WAYPOINT: a straight line from where the reference stands to the waypoint, with a
  trapezoidal speed profile (from rest, ``accel_mps2`` = MPC_ACC_HOR, cruise at
  ``cruise_speed_mps`` = MPC_XY_CRUISE or a DO_CHANGE_SPEED's, stop at the waypoint); done
  once the vehicle is within the acceptance radius (NAV_ACC_RAD, or the item's param2), then
  a hold of param1 seconds at the waypoint.
- NAV_LAND: over the landing point within ``land_xy_radius_m``, then a descent at
  ``land_speed_mps`` (MPC_LAND_SPEED) until touch-down has lasted ``land_detect_s``.
- The NMPC follows the moving reference ``tracking_lag_s`` behind (measured on sitl-sim: the
  paper's weights and horizon give a nearly constant lag along a straight segment).

A real PX4 with the same parameters flies the same geometry but not the same timing: its
jerk-limited trajectory generator (MPC_JERK_AUTO) rounds the trapezoid's corners, it slows
down before a corner rather than stopping at each waypoint (NAV_ACC_RAD and the corner angle
decide how much), and its take-off and landing add spool-up and the land detector's
hysteresis (about a second each). Expect along-track timing differences of a second or two
per waypoint on PX4; a schedule flown on PX4 needs ``timing_margin_s`` raised accordingly
(or per-waypoint times re-measured on the airframe).
"""

from __future__ import annotations

from dataclasses import dataclass

from gcs.mission.spec import FlightSpec


@dataclass(frozen=True)
class VehicleProfile:
    """How one vehicle flies its mission in time (PX4 parameter names in the docstrings)."""

    cruise_speed_mps: float = 1.0
    """MPC_XY_CRUISE: cruise speed along a waypoint leg, m/s."""
    accel_mps2: float = 1.0
    """MPC_ACC_HOR: acceleration and deceleration along a leg, m/s²."""
    takeoff_speed_mps: float = 1.0
    """MPC_TKO_SPEED: climb speed of a take-off, m/s."""
    land_speed_mps: float = 0.7
    """MPC_LAND_SPEED: descent speed of a landing, m/s."""
    acceptance_radius_m: float = 0.4
    """NAV_ACC_RAD: a waypoint is reached within this distance, m."""
    takeoff_alt_m: float = 1.0
    """MIS_TAKEOFF_ALT: take-off height above the pad, m."""
    min_takeoff_height_m: float = 0.5
    """A take-off climbs at least this far above the ground, m."""
    land_xy_radius_m: float = 0.1
    """A landing descends once this close (horizontally) to its point, m."""
    land_below_ground_m: float = 0.2
    """A descent aims this far below the ground (it stops on the ground), m."""
    land_detect_s: float = 0.5
    """Touch-down must last this long before the vehicle counts as landed, s."""
    tracking_lag_s: float = 0.05
    """The vehicle follows its moving reference this far behind in time, s."""
    timing_margin_s: float = 0.8
    """Along-track timing error the schedule must tolerate for each vehicle, s (covers the
    prediction's error against the flown track and the spread of the vehicles' starts)."""
    body_radius_m: float = 0.15
    """SIM_BODY_RAD: radius of the body sphere, m."""
    rest_margin_m: float = 0.1
    """Error budget of a vehicle at rest at its final point, m: a landing ends up to
    ``land_xy_radius_m`` off its point and drifts in the wind on the way down, a hover holds
    off its point in the wind, and the reported position wanders by centimetres for seconds.
    A vehicle moving past another one at rest there keeps ``separation_m`` plus this; pads
    and parked vehicles (where they were measured) and two vehicles at rest keep
    ``separation_m``. Measured on sitl-sim (0.9 m/s wind, 0.3 m/s gusts, 5 cm noise): a
    vehicle descending 1.0 m from the point where another had landed flew 0.89 m from it by
    their reports."""

    @classmethod
    def from_flight(cls, flight: FlightSpec) -> VehicleProfile:
        """The profile a mission's ``[flight]`` table sets (the rest: PX4 defaults)."""
        return cls(
            cruise_speed_mps=flight.cruise_speed_mps,
            acceptance_radius_m=flight.acceptance_radius_m,
            takeoff_alt_m=flight.takeoff_alt_m,
            body_radius_m=flight.body_radius_m,
        )
