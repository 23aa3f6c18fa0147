"""The live separation watch: distances between vehicles' centres from telemetry, a warning
below ``[flight] separation_m``, and a hold of the vehicle that should yield before a
predicted conflict becomes a contact (pure: no I/O, fed by the fleet core's poll loop).

Prediction: each vehicle goes on at its reported velocity for ``lookahead_s`` (constant
velocity); two vehicles conflict when they are closing (faster than ``min_closing_mps``) and
their predicted closest approach within the look-ahead is below ``separation_m``. Vehicles on
the ground (on their pads, or landed at a goal) are never part of a conflict.

Against a vehicle standing still (hovering, or held by this watch) holding the one that
moves cannot let the other pass: that is a conflict only when the bodies would come within
``contact_m`` (a warning is still given below the separation).

Who yields: of the two, only a vehicle that flies a mission and is not held already can be
held. When holding one of them alone (predicted standing still) clears the conflict, that one
is held; when both would: the one further behind its schedule (when both schedules are
known), else the one farther from its goal, else the later one in the mission's agent order.
When neither alone clears it, both are held (a standstill is safe; the operator or the
re-assignment goes on from there).

Release: a held vehicle goes on with its mission once, flying on at its resume velocity (its
cruise speed towards its current mission item), no vehicle is predicted to come within
``separation_m + release_margin_m`` of it (``contact_m + release_margin_m`` of one standing
still), and it was held at least ``min_hold_s``. A vehicle still blocked after
``stalemate_s`` by one that stands still (hovering where its path goes) is given up: the
fleet core holds it for good and lands it at the end of the flight, as it does held ones;
resolving such a plan is the planner's job.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass, field

Vec3 = tuple[float, float, float]
_ZERO: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Body:
    """One vehicle as the watch sees it at one instant (from its telemetry)."""

    agent: str
    order: int
    """Index of the agent in the mission (the deterministic tie-break: later yields)."""
    p_m: Vec3
    """Centre, world metres."""
    v_mps: Vec3
    """Velocity, world m/s."""
    on_ground: bool
    """On a pad or landed: not a conflict."""
    can_yield: bool
    """Flies a mission that a hold can pause (AUTO.MISSION towards a goal, more than the
    separation from it: one about to reach its goal is not stopped short of it)."""
    to_go_m: float = math.inf
    """Distance left to its goal along its route, metres."""
    lag_s: float | None = None
    """How far behind its schedule it is, s (None: no schedule known)."""
    resume_v_mps: Vec3 | None = None
    """The velocity it would fly if released (a held vehicle); None: standing still."""
    finishing: bool = False
    """Flies its mission within the separation of its goal (or lands there): held only to
    keep it from touching a vehicle, never merely to keep the separation."""


@dataclass(frozen=True)
class Warning:
    """Two vehicles' centres came closer than the separation."""

    agents: tuple[str, str]
    distance_m: float
    p_m: Vec3
    """Midpoint of the two centres, world metres."""


@dataclass(frozen=True)
class Hold:
    """Hold ``agent`` (AUTO.LOITER): it yields to ``yields_to``."""

    agent: str
    yields_to: str
    distance_m: float
    """Centre distance now, metres."""
    predicted_min_m: float
    """Predicted closest approach without the hold, metres."""
    in_s: float
    """Time to that closest approach, s."""


@dataclass(frozen=True)
class Release:
    """Release ``agent``: it goes on with its mission (AUTO.MISSION)."""

    agent: str
    held_s: float


@dataclass(frozen=True)
class Stalemate:
    """``agent`` has been held for ``held_s`` and ``blocked_by`` stands still in its way:
    the watch gives it up (the fleet core holds it for good, the flight goes on)."""

    agent: str
    blocked_by: str
    held_s: float


Decision = Warning | Hold | Release | Stalemate


def closest_approach(
    p_a: Vec3, v_a: Vec3, p_b: Vec3, v_b: Vec3, horizon_s: float
) -> tuple[float, float]:
    """(distance, time) of the closest approach of two points at constant velocity over
    [0, horizon_s]."""
    dp = [b - a for a, b in zip(p_a, p_b, strict=True)]
    dv = [b - a for a, b in zip(v_a, v_b, strict=True)]
    vv = sum(x * x for x in dv)
    dot = sum(x * y for x, y in zip(dp, dv, strict=True))
    t = 0.0 if vv < 1e-12 else min(max(-dot / vv, 0.0), horizon_s)
    return math.sqrt(sum((x + y * t) ** 2 for x, y in zip(dp, dv, strict=True))), t


def schedule_lag_s(elapsed_s: float, to_go_m: float, cruise_mps: float, goal_at_s: float) -> float:
    """How far behind its schedule a vehicle is, s: its arrival at the goal predicted now
    (time flown since the common start plus the distance to go at cruise speed) minus the
    scheduled arrival (negative: ahead). The same simple prediction for every vehicle, so
    the comparison of two vehicles' lags is fair."""
    return elapsed_s + to_go_m / max(cruise_mps, 1e-6) - goal_at_s


def closing_mps(a: Body, b: Body, v_a: Vec3 | None = None) -> float:
    """Speed at which the two centres approach each other now (negative: apart)."""
    va = a.v_mps if v_a is None else v_a
    dp = [y - x for x, y in zip(a.p_m, b.p_m, strict=True)]
    d = math.sqrt(sum(x * x for x in dp))
    if d < 1e-9:
        return math.inf
    dv = [y - x for x, y in zip(va, b.v_mps, strict=True)]
    return -sum(x * y for x, y in zip(dp, dv, strict=True)) / d


@dataclass
class PairMin:
    """The smallest centre distance seen between two vehicles."""

    distance_m: float = math.inf
    t_unix_s: float | None = None


@dataclass
class SeparationWatch:
    """Watches every pair of vehicles; :meth:`step` returns what to warn, hold, release."""

    separation_m: float
    lookahead_s: float = 2.0
    min_closing_mps: float = 0.05
    release_margin_m: float = 0.2
    rearm_margin_m: float = 0.1
    """A pair warned once is warned again only after it was this far above the separation."""
    min_hold_s: float = 1.0
    contact_m: float = 0.4
    """Against a vehicle standing still (hovering, held): a conflict only below this
    distance, the bodies' contact plus a margin (holding the one that moves cannot make
    the other pass; it only keeps the bodies apart)."""
    still_mps: float = 0.1
    """A vehicle slower than this stands still."""
    stalemate_s: float = 10.0
    """A vehicle held this long, with one standing still in its way, is given up."""
    enabled: bool = True
    """False: distances are still recorded, but nothing is warned, held or released."""
    held: dict[str, tuple[str, float]] = field(default_factory=dict)
    """Agent held by the watch -> (the agent it yields to, when it was held)."""
    pair_min: dict[tuple[str, str], PairMin] = field(default_factory=dict)
    warnings: int = 0
    holds: int = 0
    releases: int = 0
    stalemates: int = 0
    _warned: set[tuple[str, str]] = field(default_factory=set)

    def step(self, bodies: list[Body], now_s: float) -> list[Decision]:
        """Take one instant of the fleet's telemetry; the decisions it implies, in order."""
        flying = {b.agent: b for b in bodies if not b.on_ground}
        out: list[Decision] = []
        for a, b in itertools.combinations(sorted(flying.values(), key=lambda x: x.order), 2):
            out += self._pair(a, b, now_s)
        for agent in [a for a in self.held if a not in flying]:
            del self.held[agent]  # landed or gone: nothing to release
        out += self._releases(flying, now_s)
        return out

    def _pair(self, a: Body, b: Body, now_s: float) -> list[Decision]:
        key = (a.agent, b.agent)
        d = math.dist(a.p_m, b.p_m)
        rec = self.pair_min.setdefault(key, PairMin())
        if d < rec.distance_m:
            rec.distance_m, rec.t_unix_s = d, now_s
        if not self.enabled:
            return []
        out: list[Decision] = []
        if d < self.separation_m and key not in self._warned:
            self._warned.add(key)
            self.warnings += 1
            mid = tuple((x + y) / 2.0 for x, y in zip(a.p_m, b.p_m, strict=True))
            out.append(Warning(key, d, mid))  # type: ignore[arg-type]
        elif d > self.separation_m + self.rearm_margin_m:
            self._warned.discard(key)
        a, b = self._braking(a), self._braking(b)
        conflict = self._conflict(a, a.v_mps, b, b.v_mps)
        if conflict is None:
            return out
        d_min, t_min = conflict
        for agent in self._yielders(a, b):
            other = b.agent if agent == a.agent else a.agent
            self.held[agent] = (other, now_s)
            self.holds += 1
            out.append(Hold(agent, other, d, d_min, t_min))
        return out

    def _braking(self, body: Body) -> Body:
        """A vehicle told to hold is predicted standing still (it brakes as told)."""
        return replace_v(body, _ZERO) if body.agent in self.held else body

    def _limit_m(self, v_a: Vec3, v_b: Vec3, margin_m: float = 0.0) -> float:
        """The distance below which two vehicles conflict: the separation between two that
        move, the contact distance when one of them stands still."""
        still = min(math.hypot(*v_a), math.hypot(*v_b)) < self.still_mps
        return (self.contact_m if still else self.separation_m) + margin_m

    def _conflict(
        self, a: Body, v_a: Vec3, b: Body, v_b: Vec3, limit_m: float | None = None
    ) -> tuple[float, float] | None:
        """(closest distance, in s) of a predicted conflict, or None."""
        d_min, t_min = closest_approach(a.p_m, v_a, b.p_m, v_b, self.lookahead_s)
        closing = closing_mps(replace_v(a, v_a), replace_v(b, v_b))
        limit = self._limit_m(v_a, v_b) if limit_m is None else limit_m
        if closing > self.min_closing_mps and t_min > 0.0 and d_min < limit:
            return d_min, t_min
        return None

    def _yielders(self, a: Body, b: Body) -> list[str]:
        """Who to hold for the predicted conflict of a and b (see the module's rules)."""
        cands = [x for x in (a, b) if x.can_yield and x.agent not in self.held]
        if not cands:  # about to reach their goals: stopped only short of a contact
            finishing = [x for x in (a, b) if x.finishing and x.agent not in self.held]
            if finishing and self._conflict(a, a.v_mps, b, b.v_mps, self.contact_m) is not None:
                return [x.agent for x in finishing]
            return []
        clears = [
            x for x in cands
            if (self._conflict(a, _ZERO, b, b.v_mps, self.separation_m) if x is a
                else self._conflict(a, a.v_mps, b, _ZERO, self.separation_m)) is None
        ]  # fmt: skip
        if not clears:
            return [x.agent for x in cands]
        if len(clears) == 1:
            return [clears[0].agent]
        x, y = clears
        if x.lag_s is not None and y.lag_s is not None and x.lag_s != y.lag_s:
            return [x.agent if x.lag_s > y.lag_s else y.agent]
        if math.isfinite(x.to_go_m) and math.isfinite(y.to_go_m) and x.to_go_m != y.to_go_m:
            return [x.agent if x.to_go_m > y.to_go_m else y.agent]
        return [x.agent if x.order > y.order else y.agent]

    def _releases(self, flying: dict[str, Body], now_s: float) -> list[Decision]:
        out: list[Decision] = []
        for agent, (_other, since) in list(self.held.items()):
            if now_s - since < self.min_hold_s:
                continue
            me = flying[agent]
            v_me = me.resume_v_mps or _ZERO
            blocker: Body | None = None
            for x in flying.values():
                if x.agent == agent:
                    continue
                x = self._braking(x)
                clear = self._limit_m(v_me, x.v_mps, self.release_margin_m)
                d_min, _t = closest_approach(me.p_m, v_me, x.p_m, x.v_mps, self.lookahead_s)
                if d_min < clear and closing_mps(replace_v(me, v_me), x) > -self.min_closing_mps:
                    blocker = x
                    break
            if blocker is None:
                del self.held[agent]
                self.releases += 1
                out.append(Release(agent, now_s - since))
            elif now_s - since > self.stalemate_s and math.hypot(*blocker.v_mps) < self.still_mps:
                del self.held[agent]
                self.stalemates += 1
                out.append(Stalemate(agent, blocker.agent, now_s - since))
        return out

    def forget(self, agent: str) -> None:
        """Someone else commanded this vehicle (a new mission, a landing): not ours to
        release any more."""
        self.held.pop(agent, None)

    def overall_min(self) -> tuple[tuple[str, str], PairMin] | None:
        """The pair that came closest, and when (None before two vehicles flew)."""
        if not self.pair_min:
            return None
        return min(self.pair_min.items(), key=lambda kv: kv[1].distance_m)


def replace_v(body: Body, v_mps: Vec3) -> Body:
    """The same body at another velocity."""
    if v_mps == body.v_mps:
        return body
    return dataclasses.replace(body, v_mps=v_mps)
