"""The routing problem as typed, frozen data: vehicles, goals and the costs between all points.

Points are numbered vehicles' starts first (point ``v`` is vehicle ``v``'s start), then the
goals (point ``n_vehicles + g`` is goal ``g``). Costs are lengths in metres (a routes mission
gives the length the D*+ cost bounds, :mod:`gcs.routing.mission_plan`); a vehicle's flight time
over an edge is the cost divided by its ``speed_mps``, plus its ``leg_overhead_s`` (and its
``takeoff_s`` leaving its start on the ground, its ``landing_s`` back at its start), all in
:meth:`RoutingProblem.flight_s` and :meth:`RoutingProblem.leg_s`. ``inf`` marks an edge that
cannot be flown. The matrix is either shared by all
vehicles (shape ``(P, P)``) or one per vehicle (shape ``(V, P, P)``): one shared matrix keeps a
1000-goal problem in memory, a per-vehicle one lets vehicles see different worlds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from gcs.errors import AssignmentError

ReturnMode = Literal["start", "stay"]
RouteObjective = Literal["sum", "makespan"]


@dataclass(frozen=True)
class RouteVehicle:
    """One vehicle of a heterogeneous fleet."""

    name: str
    speed_mps: float = 5.0
    """Cruise speed: flight time of an edge = its cost / this speed + ``leg_overhead_s``."""
    capabilities: frozenset[str] = frozenset()
    """What it carries (e.g. "camera"): a goal's ``requires`` must be a subset."""
    payload_kg: float = math.inf
    """Capacity: the payloads of the goals on its route add up to at most this."""
    endurance_s: float = math.inf
    """Longest route from take-off to its end (flight, waits and service), seconds."""
    return_to: ReturnMode = "start"
    """``start``: the route ends back at the start; ``stay``: it ends at its last goal."""
    airborne: bool = False
    """It starts in the air (re-routed in flight): it leaves at once, and any wait is a hover
    that its endurance counts (on the ground the take-off waits instead)."""
    leg_overhead_s: float = 0.0
    """What each leg takes beyond its length at cruise speed (from rest to rest), s."""
    takeoff_s: float = 0.0
    """Time of the take-off, added to the legs from its start (unless ``airborne``), s."""
    landing_s: float = 0.0
    """Time of the landing, added to the legs back to its start, s."""


@dataclass(frozen=True)
class RouteGoal:
    """One goal (an inspection point, a delivery): visited once by one vehicle."""

    name: str
    service_s: float = 0.0
    """Time spent at the goal (hover for an inspection), seconds."""
    requires: frozenset[str] = frozenset()
    """Capabilities the serving vehicle must have."""
    payload_kg: float = 0.0
    """Payload it takes from the serving vehicle's capacity."""
    earliest_s: float = 0.0
    """Service may not start before this (seconds after the fleet's start)."""
    latest_s: float = math.inf
    """Service must start by this (seconds after the fleet's start)."""


@dataclass(frozen=True)
class RoutingProblem:
    """Vehicles, goals, the costs between all points and the objective."""

    vehicles: tuple[RouteVehicle, ...]
    goals: tuple[RouteGoal, ...]
    cost_m: NDArray[np.float64] = field(repr=False)
    """(P, P) shared or (V, P, P) per vehicle; P = vehicles + goals; inf = cannot be flown."""
    objective: RouteObjective = "sum"
    """``sum``: total flight time of the fleet; ``makespan``: the time the last route ends."""

    def __post_init__(self) -> None:
        n_v, n_g = len(self.vehicles), len(self.goals)
        n_p = n_v + n_g
        c = self.cost_m
        if n_v == 0:
            raise AssignmentError("a routing problem needs at least one vehicle")
        if c.ndim not in (2, 3) or c.shape[-2:] != (n_p, n_p):
            raise AssignmentError(
                f"cost matrix has shape {c.shape}; expected ({n_p}, {n_p}) or ({n_v}, {n_p}, {n_p})"
            )
        if c.ndim == 3 and c.shape[0] != n_v:
            raise AssignmentError(f"per-vehicle cost matrix has {c.shape[0]} vehicles, not {n_v}")
        if np.isnan(c).any() or (c < 0).any():
            raise AssignmentError("cost matrix has a NaN or a negative cost")
        for v in self.vehicles:
            if not (v.speed_mps > 0 and math.isfinite(v.speed_mps)):
                raise AssignmentError(f"vehicle {v.name}: speed_mps must be positive and finite")
            overheads = (v.leg_overhead_s, v.takeoff_s, v.landing_s)
            if not all(x >= 0 and math.isfinite(x) for x in overheads):
                raise AssignmentError(
                    f"vehicle {v.name}: leg_overhead_s, takeoff_s and landing_s must be >= 0"
                )
            if not v.endurance_s > 0:
                raise AssignmentError(f"vehicle {v.name}: endurance_s must be > 0")
            if not v.payload_kg >= 0:
                raise AssignmentError(f"vehicle {v.name}: payload_kg must be >= 0")
        for g in self.goals:
            if g.service_s < 0 or g.payload_kg < 0 or g.earliest_s < 0:
                raise AssignmentError(
                    f"goal {g.name}: negative service_s, payload_kg or earliest_s"
                )
            if g.latest_s < g.earliest_s:
                raise AssignmentError(f"goal {g.name}: latest_s is before earliest_s")

    @property
    def n_vehicles(self) -> int:
        """Number of vehicles (and of start points)."""
        return len(self.vehicles)

    @property
    def n_goals(self) -> int:
        """Number of goals."""
        return len(self.goals)

    def vehicle_cost_m(self, v: int) -> NDArray[np.float64]:
        """The (P, P) cost matrix vehicle ``v`` flies on."""
        return self.cost_m[v] if self.cost_m.ndim == 3 else self.cost_m

    def flight_s(self, v: int) -> NDArray[np.float64]:
        """Vehicle ``v``'s flight times between all points, seconds (inf = cannot be flown;
        0 on the diagonal). Every start counts as ``v``'s own: its take-off on the rows of
        the starts, its landing on their columns (``v`` flies from and to its own only)."""
        veh = self.vehicles[v]
        out = self.vehicle_cost_m(v) / veh.speed_mps + veh.leg_overhead_s
        n_v = self.n_vehicles
        if not veh.airborne:
            out[:n_v] += veh.takeoff_s
        out[:, :n_v] += veh.landing_s
        np.fill_diagonal(out, 0.0)
        return out

    def leg_s(self, v: int, a: int, b: int) -> float:
        """Vehicle ``v``'s flight time from point ``a`` to point ``b``, s (one entry of
        :meth:`flight_s`)."""
        if a == b:
            return 0.0
        veh = self.vehicles[v]
        t = float(self.vehicle_cost_m(v)[a, b]) / veh.speed_mps + veh.leg_overhead_s
        if a < self.n_vehicles and not veh.airborne:
            t += veh.takeoff_s
        if b < self.n_vehicles:
            t += veh.landing_s
        return t

    def out_back_s(self, v: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Vehicle ``v``'s flight times (G,) from its start to each goal, and from each goal
        back to its start (zeros when its route stays at its last goal), s."""
        veh, n_v = self.vehicles[v], self.n_vehicles
        cost = self.vehicle_cost_m(v)
        out = cost[v, n_v:] / veh.speed_mps + veh.leg_overhead_s
        if not veh.airborne:
            out = out + veh.takeoff_s
        if veh.return_to != "start":
            return out, np.zeros(self.n_goals)
        back = cost[n_v:, v] / veh.speed_mps + veh.leg_overhead_s + veh.landing_s
        return out, back


@dataclass(frozen=True)
class RouteStop:
    """One goal on a route, with its times (seconds after the fleet's start)."""

    goal: int
    arrive_s: float
    """When the vehicle reaches the goal."""
    start_s: float
    """When service starts (later than arrival when it waits for ``earliest_s``)."""
    served_s: float
    """When service is done: the goal counts as served then."""


@dataclass(frozen=True)
class VehicleRoute:
    """One vehicle's route: take off at ``depart_s``, its goals in order, the end."""

    vehicle: int
    stops: tuple[RouteStop, ...]
    depart_s: float
    """Take-off time (a delay on the pad rather than a wait in the air; 0 in the air)."""
    end_s: float
    """When the route ends: back at the start, or service done at the last goal."""
    flight_s: float
    """Time in flight between points (no service, no waits)."""

    @property
    def goals(self) -> tuple[int, ...]:
        """The goal order."""
        return tuple(s.goal for s in self.stops)

    @property
    def duration_s(self) -> float:
        """From take-off to the route's end (what the endurance limits)."""
        return self.end_s - self.depart_s if self.stops else 0.0


@dataclass(frozen=True)
class UnservedGoal:
    """A goal no route serves, and why."""

    goal: int
    reason: str


@dataclass(frozen=True)
class RoutingSolution:
    """Routes of every vehicle (empty ones included) and the goals left unserved."""

    routes: tuple[VehicleRoute, ...]
    unserved: tuple[UnservedGoal, ...]
    objective: RouteObjective
    solve_s: float
    """Wall time the solver ran."""

    @property
    def sum_flight_s(self) -> float:
        """Total flight time of the fleet."""
        return sum(r.flight_s for r in self.routes)

    @property
    def makespan_s(self) -> float:
        """When the last route ends."""
        return max((r.end_s for r in self.routes if r.stops), default=0.0)

    @property
    def cost(self) -> float:
        """The objective's value (seconds)."""
        return self.sum_flight_s if self.objective == "sum" else self.makespan_s
