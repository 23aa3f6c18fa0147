"""The geofence of one autopilot, PX4's GF_ACTION semantics: refusals up front, breach actions.

With a fence (:mod:`sitl_sim.autopilot.geofence`, set for missions with a world) and GF_ACTION
2 to 5,
targets outside it are refused before anything flies, as PX4's navigator does with
``geofence_allows_position`` (GF_ACTION 0 none and 1 warning allow them): a take-off above
the top and a reposition outside are DENIED, a mission with an item outside is not feasible
("Geofence violation for waypoint N"), an OFFBOARD position setpoint outside is ignored (the
vehicle keeps flying its last accepted setpoint; a rate-limited STATUSTEXT says so). Without
a world there is no fence, only a sanity cap: targets more than MAX_ALT_NO_FENCE_M above home
are refused. In flight (armed, in the air), with GF_ACTION 1 to 5 and GF_PREDICT on, the
predicted stop point is checked every tick; a breach says "Geofence breached: ..." and takes
GF_ACTION once (until the vehicle is predicted inside again or its mode changes):
1 warning only, 2 AUTO.LOITER where the vehicle was predicted to stop, pulled inside the fence
(as PX4's breach avoidance picks its loiter point), 3 RTL, 4 flight termination (motors off),
5 land. Pure: no sockets and no MAVLink.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from sitl_sim.autopilot.codes import SEV_CRITICAL, SEV_WARNING
from sitl_sim.autopilot.geofence import (
    GF_ACTION_HOLD,
    GF_ACTION_LAND,
    GF_ACTION_NONE,
    GF_ACTION_RTL,
    GF_ACTION_TERMINATE,
    GF_ACTION_WARN,
    MAX_ALT_NO_FENCE_M,
    BoxFence,
    predicted_stop_m,
)
from sitl_sim.autopilot.mission_items import (
    MAV_CMD_NAV_LAND,
    MISSION_TYPE_MISSION,
    POSITION_COMMANDS,
    POSITION_FRAMES,
    MissionItem,
    item_world_point,
)
from sitl_sim.autopilot.modes import FlightMode
from sitl_sim.dynamics.plant import FloatArray

if TYPE_CHECKING:
    from sitl_sim.autopilot.commander import Autopilot

REFUSAL_TEXT_PERIOD_S = 2.0
"""At most one STATUSTEXT about ignored offboard setpoints per this many seconds (wall)."""


class FenceGuard:
    """The fence of one vehicle (None: no world) and what it refuses and does on a breach."""

    def __init__(self, autopilot: Autopilot) -> None:
        self._ap = autopilot
        self.box: BoxFence | None = None
        self.breaches = 0
        self._acted_mode: FlightMode | None = None
        self._refusal_wall = -math.inf

    @property
    def action(self) -> int:
        """GF_ACTION now."""
        return int(self._ap.params.get("GF_ACTION"))

    def target_problem(self, point_m: FloatArray) -> str | None:
        """Why a commanded target is refused (None: allowed)."""
        if self.box is None:
            if float(point_m[2]) - float(self._ap.home_m[2]) > MAX_ALT_NO_FENCE_M:
                return f"more than {MAX_ALT_NO_FENCE_M:.0f} m above home"
            return None
        if self.action in (GF_ACTION_NONE, GF_ACTION_WARN):
            return None
        why = self.box.violation(point_m)
        return None if why is None else f"outside geofence: {why}"

    def allows(self, point_m: FloatArray, what: str) -> bool:
        """True when ``point_m`` may be flown to; else a STATUSTEXT "<what>: <why>"."""
        why = self.target_problem(point_m)
        if why is not None:
            self._ap.text(SEV_CRITICAL, f"{what}: {why}")
        return why is None

    def allows_setpoint(self, wall: float, pos_m: FloatArray | None) -> bool:
        """An OFFBOARD position setpoint outside is ignored, with a rate-limited STATUSTEXT."""
        why = None if pos_m is None else self.target_problem(pos_m)
        if why is None:
            return True
        if wall - self._refusal_wall >= REFUSAL_TEXT_PERIOD_S:
            self._refusal_wall = wall
            self._ap.text(SEV_WARNING, f"Setpoint refused: {why}")
        return False

    def mission_problem(self, mission_type: int, items: list[MissionItem]) -> str | None:
        """PX4's feasibility check of an uploaded mission against the fence (None: feasible)."""
        if mission_type != MISSION_TYPE_MISSION:
            return None
        home = self._ap.home_m
        for item in items:
            if item.command not in POSITION_COMMANDS or item.frame not in POSITION_FRAMES:
                continue  # a delay, a speed change, RTL: no position of its own
            point = item_world_point(item, self._ap.origin, home, home)
            if item.command == MAV_CMD_NAV_LAND:
                point[2] = home[2]  # a landing descends to the ground: only where counts
            if self.target_problem(point) is not None:
                self._ap.text(SEV_CRITICAL, f"Geofence violation for waypoint {item.seq}")
                return f"item {item.seq} outside the geofence"
        return None

    def tick(self, t: float, x: FloatArray) -> None:
        """The in-flight check: act on a (predicted) breach once."""
        ap = self._ap
        action = self.action
        if self.box is None or action == GF_ACTION_NONE:
            return
        if not ap.armed or ap.crashed or not ap.in_air:
            self._acted_mode = None
            return
        p = x[0:3]
        if int(ap.params.get("GF_PREDICT")):
            p = predicted_stop_m(x[0:3], x[3:6], ap.tasks.accel_mps2())
        why = self.box.violation(p)
        if why is None:
            self._acted_mode = None
            return
        if self._acted_mode is ap.mode:
            return  # already acted; the operator's next mode change is checked again
        self.breaches += 1
        ap.text(SEV_CRITICAL, f"Geofence breached: {why}")
        self._act(t, action, p)
        self._acted_mode = ap.mode

    def _act(self, t: float, action: int, stop_m: FloatArray) -> None:
        ap = self._ap
        assert self.box is not None
        if action == GF_ACTION_HOLD:
            ap.mode = FlightMode.HOLD
            hold = ap.tasks.hold()
            ap.plan.run(t, self.box.clamp(stop_m), [hold], None)
        elif action == GF_ACTION_RTL:
            ap.rtl(t)
        elif action == GF_ACTION_LAND:
            ap.land(t)
        elif action == GF_ACTION_TERMINATE:
            ap.disarm_in_air(t, "Flight termination: geofence")


def world_fence(mission_path: str | None, body_radius_m: float) -> BoxFence | None:
    """The fence of a simulator's mission world (None without a mission)."""
    if mission_path is None:
        return None
    from gcs.mission.spec import load_mission

    world = load_mission(mission_path).world
    return BoxFence.from_world(world.bounds_min_m, world.bounds_max_m, body_radius_m)


def install(vehicle: Any, box: BoxFence | None) -> None:
    """Give a vehicle its fence and check its mission uploads against it."""
    guard: FenceGuard = vehicle.autopilot.fence
    guard.box = box
    vehicle.protocol.feasibility = guard.mission_problem
