"""Deconfliction of routes: every vehicle's route predicted in time, the pairs that come closer
than ``separation_m``, and start delays (waited on the pad) that keep them apart.

The same prioritised planning as for one-to-one paths (:func:`gcs.planning.deconflict.resolve
.resolve`), with delays only: a route is a chain of legs between goals, and re-planning one leg
in space would move the goals it serves. A delay is added to the route's own departure (its
wait for a time window), so a delayed route may miss a goal's ``latest_s``; those goals are
named (``late_goals``). Vehicles without a route stay parked on their pads, an obstacle for
the others.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from gcs.mission.spec import Mission, Vec3
from gcs.planning.deconflict.conflicts import (
    SAMPLE_DT_S,
    Conflict,
    Samples,
    find_conflicts,
    min_separation_m,
)
from gcs.planning.deconflict.predict import FlightLegs, Trajectory, predict
from gcs.planning.deconflict.profile import VehicleProfile
from gcs.planning.deconflict.resolve import Change, resolve
from gcs.planning.deconflict.schedule import trajectory_samples
from gcs.routing.route_legs import RouteLegs


@dataclass(frozen=True)
class RouteDeconfliction:
    """Routes with the start delays that separate them, and what the prediction says."""

    routes: dict[str, RouteLegs]
    """Agent id -> its route's legs with the added delay (agents with a route only)."""
    added_delay_s: dict[str, float]
    """Agent id -> delay added to its route's departure, s (0: unchanged)."""
    predicted_min_separation_m: float
    """Least predicted distance between two centres, as flown (inf: fewer than 2), m."""
    conflicts_before: tuple[Conflict, ...]
    """Conflicts of the routes as planned, before any delay."""
    unresolved: tuple[Conflict, ...]
    """Conflicts left (a flight with any is refused unless deconfliction is off)."""
    changes: tuple[Change, ...]
    predicted_end_s: float
    """When the last vehicle comes to rest, predicted, s after go."""
    late_goals: tuple[str, ...]
    """Goals whose ``latest_s`` the delayed route misses (predicted)."""
    enabled: bool
    served_s: dict[str, float] = dataclasses.field(default_factory=dict)
    """Goal id -> when its hold is done, predicted with the delays and the holds as flown
    (a wait for ``earliest_s`` is set from the earliest arrival: it may end later than the
    routing's time), s after go."""
    ends_s: dict[str, float] = dataclasses.field(default_factory=dict)
    """Agent id -> when its route comes to rest (landed, or holding at its last goal),
    predicted, s after go."""
    beyond_battery: tuple[str, ...] = ()
    """Agents whose predicted flight (from take-off, or from the start in the air, to rest)
    is longer than their ``endurance_s`` less ``[flight] battery_reserve``."""

    def to_json(self) -> dict[str, Any]:
        """What plan.json says about the routes' schedule (inf as null)."""

        def conflict(c: Conflict) -> dict[str, Any]:
            return {"a": c.a, "b": c.b, "time_s": c.time_s, "distance_m": c.distance_m}

        sep = self.predicted_min_separation_m
        return {
            "enabled": self.enabled,
            "added_delay_s": self.added_delay_s,
            "predicted_min_separation_m": sep if math.isfinite(sep) else None,
            "predicted_end_s": self.predicted_end_s,
            "conflicts_before": [conflict(c) for c in self.conflicts_before],
            "unresolved": [conflict(c) for c in self.unresolved],
            "changes": [c.describe() for c in self.changes],
            "late_goals": list(self.late_goals),
            "served_s": self.served_s,
            "ends_s": self.ends_s,
            "beyond_battery": list(self.beyond_battery),
        }


def deconflict_routes(
    routes: dict[str, RouteLegs],
    mission: Mission,
    *,
    enabled: bool = True,
    parked_m: Mapping[str, Vec3] | None = None,
) -> RouteDeconfliction:
    """Predict, check and (``enabled``) delay the routes; see the module docstring.
    ``parked_m``: more vehicles that stay where they are (wrecks, held vehicles)."""
    flight = mission.flight
    profile = VehicleProfile.from_flight(flight)
    sep = flight.separation_m
    parked = {a.id: a.start_m for a in mission.agents if a.id not in routes}
    parked.update(parked_m or {})
    legs = {a: r.legs for a, r in routes.items()}
    before = _conflicts(legs, parked, profile, sep)
    final: dict[str, FlightLegs] = legs
    changes: tuple[Change, ...] = ()
    if enabled and before:
        res = resolve(legs, profile, sep, parked_m=parked)
        final = {
            a: dataclasses.replace(lg, start_delay_s=legs[a].start_delay_s + lg.start_delay_s)
            for a, lg in res.legs.items()
        }
        changes = tuple(res.changes)
    trajs = {a: predict(lg, profile) for a, lg in final.items()}
    s = _samples(trajs, parked)
    unresolved = tuple(
        find_conflicts(s, sep, profile.timing_margin_s, profile.rest_margin_m)
        if enabled
        else before
    )
    added = {a: round(final[a].start_delay_s - legs[a].start_delay_s, 3) for a in legs}
    new_routes = {a: dataclasses.replace(r, legs=final[a]) for a, r in routes.items()}
    return RouteDeconfliction(
        routes=new_routes,
        added_delay_s=added,
        predicted_min_separation_m=min_separation_m(s),
        conflicts_before=tuple(before),
        unresolved=unresolved,
        changes=tuple(changes),
        predicted_end_s=max((t.end_s for t in trajs.values()), default=0.0),
        late_goals=_late_goals(new_routes, trajs, mission),
        enabled=enabled,
        served_s=_served_s(new_routes, trajs),
        ends_s={a: t.end_s for a, t in trajs.items()},
        beyond_battery=_beyond_battery(final, trajs, mission),
    )


def _conflicts(
    legs: dict[str, FlightLegs], parked: dict[str, Vec3], profile: VehicleProfile, sep: float
) -> list[Conflict]:
    trajs = {a: predict(lg, profile) for a, lg in legs.items()}
    return find_conflicts(
        _samples(trajs, parked), sep, profile.timing_margin_s, profile.rest_margin_m
    )


def _samples(trajs: dict[str, Trajectory], parked: dict[str, Vec3]) -> Samples:
    """Flying and parked vehicles on one time grid, with who moves and who rests when."""
    horizon_s = max((t.end_s for t in trajs.values()), default=0.0) + 1.0
    return trajectory_samples(trajs, parked, horizon_s)


def _served_s(routes: dict[str, RouteLegs], trajs: dict[str, Trajectory]) -> dict[str, float]:
    """Goal id -> predicted end of its hold (arrival at its waypoint, then the hold)."""
    out: dict[str, float] = {}
    for a, r in routes.items():
        first = 1 if r.legs.takeoff_z_m is not None else 0  # waypoint_times_s: take-off first
        for goal, k in r.goal_waypoints.items():
            out[goal] = trajs[a].waypoint_times_s[first + k] + r.legs.hold_at(k)
    return out


def _beyond_battery(
    legs: dict[str, FlightLegs], trajs: dict[str, Trajectory], mission: Mission
) -> tuple[str, ...]:
    """Agents whose predicted flight outlasts the flight time their battery may give: a
    hold's wait set from the earliest arrival, or a start delay hovered in the air, can make
    a route longer than the routing's."""
    budget = 1.0 - mission.flight.battery_reserve
    out = []
    for a in mission.agents:
        if a.id not in legs or not math.isfinite(a.endurance_s):
            continue
        lg = legs[a.id]
        takeoff_s = lg.start_delay_s if lg.takeoff_z_m is not None else 0.0
        if trajs[a.id].end_s - takeoff_s > a.endurance_s * budget + SAMPLE_DT_S:
            out.append(a.id)
    return tuple(out)


def _late_goals(
    routes: dict[str, RouteLegs], trajs: dict[str, Trajectory], mission: Mission
) -> tuple[str, ...]:
    """Goals whose predicted arrival (with the delays) is after their ``latest_s``."""
    latest = {g.id: g.latest_s for g in mission.goals if math.isfinite(g.latest_s)}
    late = []
    for a, r in routes.items():
        tr = trajs[a]
        first = 1 if r.legs.takeoff_z_m is not None else 0  # waypoint_times_s: take-off first
        for goal, k in r.goal_waypoints.items():
            limit = latest.get(goal)
            if limit is not None and tr.waypoint_times_s[first + k] > limit + SAMPLE_DT_S:
                late.append(goal)
    return tuple(sorted(late))
