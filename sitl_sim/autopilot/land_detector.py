"""Land detection of the autopilot, PX4-like: take-off and touch-down from height above the
ground and speed, and when a vehicle idle on the ground disarms itself (COM_DISARM_LAND
simulated seconds after a landing, COM_DISARM_PRFLT wall seconds after arming without a
take-off: an operator's or a link's delay, which --speed must not shorten)."""

from __future__ import annotations

from sitl_sim.autopilot.params import ParamStore

LAND_DETECT_HEIGHT_M = 0.05
"""Height above ground under which a slow vehicle counts as touching down, m."""
LAND_DETECT_SPEED_MPS = 0.25
LAND_DETECT_TIME_S = 0.5
"""Touch-down must last this long before the vehicle counts as landed, s."""
TAKEOFF_DETECT_HEIGHT_M = 0.15


def touching(height_m: float, speed_mps: float) -> bool:
    """True when the vehicle is on (or just above) the ground and slow."""
    return height_m < LAND_DETECT_HEIGHT_M and speed_mps < LAND_DETECT_SPEED_MPS


class LandDetector:
    """Timers of one vehicle's land detection: touch-down duration, idle time on the ground."""

    def __init__(self, params: ParamStore) -> None:
        self.params = params
        self._flew_since_arm = False
        self._idle_since: float | None = None
        self._touch_since: float | None = None

    def on_arm(self) -> None:
        """The vehicle was armed: it has not flown yet, and is not idle yet."""
        self._flew_since_arm = False
        self._idle_since = None

    def took_off(self, flying: bool, height_m: float) -> bool:
        """On the ground: True when the motors drive it and it has left the ground."""
        if flying and height_m > TAKEOFF_DETECT_HEIGHT_M:
            self._flew_since_arm = True
            self._idle_since = None
            return True
        return False

    def idle_too_long(self, t: float, wall: float, flying: bool) -> bool:
        """On the ground and armed: True when it has idled long enough to auto-disarm."""
        if flying:
            self._idle_since = None
            return False
        now = t if self._flew_since_arm else wall
        self._idle_since = now if self._idle_since is None else self._idle_since
        name = "COM_DISARM_LAND" if self._flew_since_arm else "COM_DISARM_PRFLT"
        limit = self.params.get(name)
        return limit >= 0 and now - self._idle_since >= limit

    def touched_down(self, t: float, height_m: float, speed_mps: float, wants_ground: bool) -> bool:
        """In the air: True once a wanted touch-down has lasted LAND_DETECT_TIME_S (landed)."""
        if not (touching(height_m, speed_mps) and wants_ground):
            self._touch_since = None
            return False
        self._touch_since = t if self._touch_since is None else self._touch_since
        if t - self._touch_since < LAND_DETECT_TIME_S:
            return False
        self._touch_since = None
        self._idle_since = t
        return True
