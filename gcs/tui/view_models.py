"""Small, frozen view models the widgets draw: what the TUI shows, not how the core keeps it.

The controller turns the ground-station core's state into these; widgets only read them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

Vec3 = tuple[float, float, float]
LogLevel = Literal["info", "ok", "warn", "error", "status"]

LINK_QUIET_S = 2.0
"""A vehicle whose last message is older than this is shown as quiet (red row)."""
PREDICTION_FRESH_S = 1.5
"""Predicted positions older than this are not shown (the vehicle sends them at 2 Hz)."""


@dataclass(frozen=True)
class VehicleView:
    """One vehicle as the fleet table and the map show it."""

    sysid: int
    """MAVLink system id."""
    agent: str | None
    """Agent id the vehicle flies, or None when it matches no agent."""
    mode: str
    """Flight mode name, e.g. "AUTO.MISSION"."""
    armed: bool
    """Armed state from the autopilot's heartbeat."""
    battery_pct: float | None
    """Remaining battery, percent, or None when unknown."""
    p_world_m: Vec3 | None
    """Position in the world frame (x east, y north, z up), metres, or None when unknown."""
    goal: str | None
    """Assigned goal id, or None."""
    dist_to_go_m: float | None
    """Distance to the assigned goal, metres, or None."""
    link_age_s: float
    """Seconds since the last message from the vehicle."""
    landed: bool | None = None
    """Landed state (EXTENDED_SYS_STATE), None when unknown."""
    crashed: bool = False
    """The vehicle reported an emergency (crash)."""
    goal_reached: bool = False
    """The vehicle came within the acceptance radius of its goal (dist_to_go_m is then the
    closest approach)."""
    predicted_m: tuple[Vec3, ...] = ()
    """The vehicle's own predicted positions over its controller's horizon, world metres (a
    vehicle that avoids others onboard sends them); () when none is fresh."""
    served: tuple[str, ...] = ()
    """Goals of the vehicle's route it served so far (a routes mission), in route order."""
    route_len: int = 0
    """Goals on the vehicle's route (0: a one-to-one mission or no route)."""

    @property
    def quiet(self) -> bool:
        """True when the link has gone quiet."""
        return self.link_age_s > LINK_QUIET_S


@dataclass(frozen=True)
class RouteView:
    """One vehicle's planned route (a routes mission), as the map and the routes panel show it."""

    agent: str
    goals: tuple[str, ...]
    """Its goals in flight order."""
    served_s: tuple[float, ...]
    """Predicted time each goal is served, s after go (the start delay included)."""
    end_s: float
    """Predicted end of the route (back above the pad, or at the last goal), s after go."""
    delay_s: float
    """Start delay the deconfliction added (waited on the pad), s."""
    points_m: tuple[Vec3, ...]
    """The flown polyline: start, then every waypoint, world metres."""


@dataclass(frozen=True)
class RoutesModel:
    """A routes mission planned: every route, the goals left out and the schedule's check."""

    routes: tuple[RouteView, ...]
    objective: str
    """The routes' objective (sum or makespan)."""
    unserved: tuple[tuple[str, str], ...]
    """(goal, why) of every goal no route serves."""
    predicted_end_s: float
    """When the last vehicle comes to rest, predicted, s after go."""
    predicted_min_separation_m: float
    """Least predicted distance between two vehicles' centres (inf: fewer than 2), m."""
    separation_m: float
    """The mission's separation_m."""
    conflicts_left: int
    """Predicted conflicts the start delays did not resolve (uploading is then refused)."""

    def owner_of(self) -> dict[str, str]:
        """Goal id -> the agent whose route serves it."""
        return {g: r.agent for r in self.routes for g in r.goals}


@dataclass(frozen=True)
class LogEntry:
    """One line of the event log."""

    level: LogLevel
    """Severity / kind of the line."""
    text: str
    """What happened."""
    sysid: int | None = None
    """Vehicle the line is about, or None for the whole fleet."""


@dataclass(frozen=True)
class MapModel:
    """The known map, as the map view needs it."""

    occupancy: NDArray[np.int8]
    """Voxel grid (nx, ny, nz): 0 free, 1 occupied, -1 unknown."""
    origin_m: Vec3
    """World position of the grid's lower corner, metres."""
    resolution_m: float
    """Voxel edge, metres."""
    starts_m: dict[str, Vec3]
    """Start position of every agent, world metres."""
    goals_m: dict[str, Vec3]
    """Position of every goal, world metres."""

    @property
    def shape(self) -> tuple[int, int, int]:
        """Grid size (nx, ny, nz)."""
        nx, ny, nz = self.occupancy.shape
        return (int(nx), int(ny), int(nz))

    def slice_alt_m(self, k: int) -> float:
        """World z of the centre of slice k, metres."""
        return self.origin_m[2] + (k + 0.5) * self.resolution_m

    def slice_of(self, z_m: float) -> int:
        """Slice index that holds a world z, clamped to the grid."""
        k = int(np.floor((z_m - self.origin_m[2]) / self.resolution_m))
        return max(0, min(self.shape[2] - 1, k))
