"""Which goals of a routes mission were served, by whom and when (no I/O here).

A vehicle flying a route holds at each of its goals (the waypoint's hold: a wait for the goal's
``earliest_s`` and its ``service_s``). A goal counts as served when the vehicle, having been
within the acceptance radius of the goal while flying to (or holding at) its waypoint, moves
on to a later item: the autopilot advances only when the hold is done. The last waypoint of a
route that ends hovering is never left: it is served once the vehicle has stayed near it for
its whole hold. ``t_served_s`` is vehicle time since the flight's go (what the route plan's
``served_s`` predicts).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

from gcs.core import events as ev
from gcs.mission.spec import Vec3
from gcs.track import TrackSample


@dataclass(frozen=True)
class Stop:
    """One goal of a vehicle's route as its uploaded mission flies it."""

    goal: str
    seq: int
    """Seq of the mission item (a waypoint) that holds at the goal."""
    p_world_m: Vec3
    hold_s: float
    """How long the item holds there (wait and service), s."""
    last: bool
    """The route ends at this item (no later item to move on to)."""


@dataclass(frozen=True)
class Served:
    """A goal served: by which vehicle, when, and how close it came."""

    agent: str
    t_served_s: float
    """Vehicle time since go, s."""
    distance_m: float


@dataclass
class _Watch:
    stops: tuple[Stop, ...]
    t0_boot_s: float | None = None
    """Vehicle time of the flight's go (its first sample since then)."""
    since_wall_s: float = -math.inf
    """Samples before this (a new route's upload) are not read for these stops."""
    near_since_boot_s: dict[str, float] = field(default_factory=dict)
    closest_m: dict[str, float] = field(default_factory=dict)


class RouteService:
    """Served goals of every vehicle's route, fed with the vehicles' new track samples."""

    def __init__(self, stops: dict[str, tuple[Stop, ...]]) -> None:
        """``stops``: agent id -> the stops of its route, in flight order."""
        self._watch = {agent: _Watch(s) for agent, s in stops.items()}
        self._given: dict[str, list[str]] = {a: [x.goal for x in s] for a, s in stops.items()}
        self.planned_for = {stop.goal: agent for agent, st in stops.items() for stop in st}
        """Goal id -> the vehicle the first plan gave it to."""
        self.served: dict[str, Served] = {}
        """Goal id -> who served it and when."""

    @property
    def goals(self) -> tuple[str, ...]:
        """Every goal of every route (once), agent by agent in route order, then the goals
        the first plan gave that no route holds now (a re-routing left them out)."""
        on_routes = (s.goal for w in self._watch.values() for s in w.stops)
        return tuple(dict.fromkeys([*on_routes, *self.planned_for]))

    def route(self, agent: str) -> tuple[str, ...]:
        """The goals of ``agent``'s route in order (empty if it has none)."""
        w = self._watch.get(agent)
        return () if w is None else tuple(s.goal for s in w.stops)

    def given(self, agent: str) -> tuple[str, ...]:
        """The route ``agent`` flew: the goals it served, then the rest of its latest route
        (a goal a re-routing moved to another vehicle before it served it is left out)."""
        return tuple(self._given.get(agent, ()))

    def served_by(self, agent: str) -> tuple[str, ...]:
        """The goals ``agent`` served, in the order it served them."""
        return tuple(g for g, s in self.served.items() if s.agent == agent)

    def assign(self, agent: str, stops: tuple[Stop, ...], since_wall_s: float) -> None:
        """A new route for ``agent`` (re-routing), watched from ``since_wall_s`` on; what was
        served stays served, and times stay counted from the flight's go; its goals leave
        the route of the vehicle that had them (a lost one)."""
        old = self._watch.get(agent)
        t0 = old.t0_boot_s if old is not None else None
        self._watch[agent] = _Watch(stops, t0_boot_s=t0, since_wall_s=since_wall_s)
        given = self._given.setdefault(agent, [])  # what it served, then its new route
        given[:] = [g for g in given if self._served_by(g, agent)] + [x.goal for x in stops]
        moved = {x.goal for x in stops}
        for other, w in self._watch.items():  # a goal is on one route at a time
            if other != agent and any(x.goal in moved for x in w.stops):
                w.stops = tuple(x for x in w.stops if x.goal not in moved)
                self._given[other] = [
                    g for g in self._given.get(other, ()) if g not in moved
                    or self._served_by(g, other)
                ]  # fmt: skip

    def _served_by(self, goal: str, agent: str) -> bool:
        s = self.served.get(goal)
        return s is not None and s.agent == agent

    def to_json(self, unix_of: Callable[[float], float]) -> dict[str, Any]:
        """The service's state for a checkpoint (``unix_of``: monotonic -> Unix seconds)."""
        return {
            "planned_for": self.planned_for,
            "given": {a: list(gs) for a, gs in list(self._given.items())},
            "served": {
                g: {**asdict(s), "distance_m": s.distance_m if math.isfinite(s.distance_m)
                    else None}
                for g, s in list(self.served.items())
            },
            "watch": {
                agent: {
                    "stops": [asdict(x) for x in w.stops],
                    "t0_boot_s": w.t0_boot_s,
                    "since_unix_s": unix_of(w.since_wall_s) if math.isfinite(w.since_wall_s)
                    else None,
                    "near_since_boot_s": w.near_since_boot_s,
                    "closest_m": w.closest_m,
                }
                for agent, w in list(self._watch.items())  # a re-routing thread may add one
            },
        }  # fmt: skip

    @classmethod
    def from_json(
        cls, data: dict[str, Any], monotonic_of: Callable[[float], float]
    ) -> RouteService:
        """The service a checkpoint recorded (:meth:`to_json`); KeyError, TypeError or
        ValueError on a record of the wrong shape."""
        out = cls({})
        for agent, w in data["watch"].items():
            stops = tuple(
                Stop(str(x["goal"]), int(x["seq"]), tuple(float(c) for c in x["p_world_m"]),  # type: ignore[arg-type]
                     float(x["hold_s"]), bool(x["last"]))
                for x in w["stops"]
            )  # fmt: skip
            since = w["since_unix_s"]
            out._watch[agent] = _Watch(
                stops,
                t0_boot_s=None if w["t0_boot_s"] is None else float(w["t0_boot_s"]),
                since_wall_s=-math.inf if since is None else monotonic_of(float(since)),
                near_since_boot_s={str(k): float(v) for k, v in w["near_since_boot_s"].items()},
                closest_m={str(k): float(v) for k, v in w["closest_m"].items()},
            )
        out.planned_for = {str(g): str(a) for g, a in data["planned_for"].items()}
        out._given = {str(a): [str(g) for g in gs] for a, gs in data["given"].items()}
        out.served = {
            str(g): Served(
                str(s["agent"]),
                float(s["t_served_s"]),
                math.nan if s["distance_m"] is None else float(s["distance_m"]),
            )
            for g, s in data["served"].items()
        }
        return out

    def passed_unwatched(self, agent: str, mission_seq: int, t_boot_s: float) -> list[str]:
        """Goals of ``agent``'s route whose waypoint its mission is past (``mission_seq``)
        but nobody saw served (the ground station was down): served, since the autopilot
        leaves a waypoint only once its hold is done; timed at ``t_boot_s``."""
        w = self._watch.get(agent)
        if w is None or w.t0_boot_s is None:
            return []
        out = []
        for stop in w.stops:
            if stop.goal not in self.served and mission_seq > stop.seq:
                d = w.closest_m.get(stop.goal, math.nan)
                self.served[stop.goal] = Served(agent, t_boot_s - w.t0_boot_s, d)
                out.append(stop.goal)
        return out

    def mission_time_s(self, agent: str, t_boot_s: float) -> float | None:
        """Vehicle time ``t_boot_s`` of ``agent`` as time since the flight's go (None: not
        seen since the go)."""
        w = self._watch.get(agent)
        return None if w is None or w.t0_boot_s is None else t_boot_s - w.t0_boot_s

    def start_clock(self, agent: str, t_boot_s: float) -> None:
        """``agent``'s vehicle time when its mission started (MISSION_START accepted): its
        served times count from then, pad delay included. Kept once set: a re-routing counts
        from the flight's go too; without it the first sample since the go starts the clock."""
        w = self._watch.get(agent)
        if w is not None and w.t0_boot_s is None and t_boot_s >= 0:
            w.t0_boot_s = t_boot_s

    def unserved(self) -> tuple[str, ...]:
        """Goals of the routes not served yet, in route order."""
        return tuple(g for g in self.goals if g not in self.served)

    def update(
        self, agent: str, samples: list[TrackSample], since_wall_s: float, acceptance_m: float
    ) -> list[ev.GoalServed]:
        """Read ``agent``'s new samples (those from ``since_wall_s``, the go, on); return the
        goals they show served."""
        w = self._watch.get(agent)
        if w is None:
            return []
        out: list[ev.GoalServed] = []
        for s in samples:
            if s.t_wall_s < max(since_wall_s, w.since_wall_s):
                continue
            if w.t0_boot_s is None:
                w.t0_boot_s = s.t_boot_s
            for stop in w.stops:
                if stop.goal in self.served:
                    continue
                done = self._step(agent, w, stop, s, acceptance_m)
                if done is not None:
                    self.served[stop.goal] = done
                    out.append(
                        ev.GoalServed(
                            agent=agent, goal=stop.goal, t_served_s=done.t_served_s,
                            distance_m=done.distance_m,
                        )
                    )  # fmt: skip
        return out

    @staticmethod
    def _step(
        agent: str, w: _Watch, stop: Stop, s: TrackSample, acceptance_m: float
    ) -> Served | None:
        """The stop served by this sample, or None."""
        assert w.t0_boot_s is not None
        if s.mission_seq == stop.seq:
            d = math.dist(s.p_world_m, stop.p_world_m)
            w.closest_m[stop.goal] = min(w.closest_m.get(stop.goal, math.inf), d)
            if d > acceptance_m:
                if stop.last:  # a hover's hold counts only while it stays near
                    w.near_since_boot_s.pop(stop.goal, None)
                return None
            since = w.near_since_boot_s.setdefault(stop.goal, s.t_boot_s)
            if stop.last and s.t_boot_s - since >= stop.hold_s:
                return Served(agent, s.t_boot_s - w.t0_boot_s, w.closest_m[stop.goal])
            return None
        if s.mission_seq > stop.seq and stop.goal in w.near_since_boot_s:
            return Served(agent, s.t_boot_s - w.t0_boot_s, w.closest_m[stop.goal])
        return None
