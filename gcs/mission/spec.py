"""Mission files: TOML loaded into frozen, validated dataclasses.

Every validation error is a :class:`gcs.errors.MissionError` naming the file, the field
(dotted, with list indices, e.g. ``agents[2].start_m``) and what is wrong.
Coordinates are in the world frame: x east, y north, z up, metres.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from gcs.errors import MissionError
from gcs.frames import GeoOrigin

Vec3 = tuple[float, float, float]
Objective = Literal["sum", "bottleneck"]
OccupiedMode = Literal["impassable", "reference"]
AtGoal = Literal["land", "hover"]
Assignment = Literal["one-to-one", "routes"]
RouteObjective = Literal["sum", "makespan"]
ReturnMode = Literal["start", "stay"]
DEFAULT_ROUTE_TIME_LIMIT_S = 3.0
"""Time the routing solver may take when the mission sets no [planner] time_limit_s (at
least: a larger problem gets ROUTE_TIME_PER_GOAL_S per goal, see default_route_time_limit_s)."""
ROUTE_TIME_PER_GOAL_S = 0.03
"""The default limit's time per goal: 6 s for two hundred goals, 30 s for a thousand, 3 s up
to a hundred."""
ROUTE_TIME_MAX_S = 60.0
"""The default limit's most: a mission with more goals sets its own if it wants more."""


def default_route_time_limit_s(n_goals: int) -> float:
    """The routing solver's time limit when the mission sets none, for ``n_goals`` goals:
    the search of a large problem needs time in proportion to its size for the same quality
    (the gap to a ten times longer search; bench/routes.py)."""
    return min(ROUTE_TIME_MAX_S, max(DEFAULT_ROUTE_TIME_LIMIT_S, ROUTE_TIME_PER_GOAL_S * n_goals))


INSIDE_TOL_M = 1e-9
"""A point this close to an obstacle's surface counts as inside (voxel centres computed in
floating point, e.g. 0.6000000000000005, must not slip out of a face at 0.6)."""

DEFAULT_ORIGIN_LLA: Vec3 = (65.6177, 22.1370, 10.0)
"""Fixed default geodetic origin (Luleå, the paper's lab) when a mission gives none."""


@dataclass(frozen=True)
class Box:
    """Axis-aligned box obstacle."""

    min_m: Vec3
    """Lower corner (x, y, z), world metres."""
    max_m: Vec3
    """Upper corner (x, y, z), world metres."""
    kind: Literal["box"] = "box"
    """Obstacle kind tag."""

    def contains(self, p_world_m: Vec3) -> bool:
        """True when the point lies inside the closed box."""
        t = INSIDE_TOL_M
        return all(
            lo - t <= v <= hi + t
            for lo, v, hi in zip(self.min_m, p_world_m, self.max_m, strict=True)
        )


@dataclass(frozen=True)
class Cylinder:
    """Vertical cylinder obstacle."""

    center_m: tuple[float, float]
    """Axis position (x, y), world metres."""
    radius_m: float
    """Radius, metres."""
    z_m: tuple[float, float]
    """Bottom and top z, world metres."""
    kind: Literal["cylinder"] = "cylinder"
    """Obstacle kind tag."""

    def contains(self, p_world_m: Vec3) -> bool:
        """True when the point lies inside the closed cylinder."""
        dx = p_world_m[0] - self.center_m[0]
        dy = p_world_m[1] - self.center_m[1]
        t = INSIDE_TOL_M
        inside_z = self.z_m[0] - t <= p_world_m[2] <= self.z_m[1] + t
        return inside_z and math.hypot(dx, dy) <= self.radius_m + t


Obstacle = Box | Cylinder


@dataclass(frozen=True)
class WorldSpec:
    """The known 3D map: bounds, resolution, geodetic origin, obstacles and an optional OctoMap."""

    bounds_min_m: Vec3
    """Lower corner of the mapped volume, world metres."""
    bounds_max_m: Vec3
    """Upper corner of the mapped volume, world metres."""
    resolution_m: float
    """Voxel edge length, metres."""
    origin_lla: Vec3 = DEFAULT_ORIGIN_LLA
    """Latitude (deg), longitude (deg), altitude AMSL (m) of the world origin."""
    map_path: Path | None = None
    """OctoMap .bt file (resolved against the mission file's folder), or None."""
    obstacles: tuple[Obstacle, ...] = ()
    """Box and cylinder obstacles, rasterised at the resolution."""

    @property
    def geo_origin(self) -> GeoOrigin:
        """The origin as a frame-conversion object."""
        return GeoOrigin(*self.origin_lla)

    @property
    def shape(self) -> tuple[int, int, int]:
        """Grid size (nx, ny, nz) in voxels."""
        return tuple(  # type: ignore[return-value]
            max(1, round((hi - lo) / self.resolution_m))
            for lo, hi in zip(self.bounds_min_m, self.bounds_max_m, strict=True)
        )

    def voxel_of(self, p_world_m: Vec3) -> tuple[int, int, int]:
        """Index of the voxel that contains a point: floor((p - origin) / resolution)."""
        return tuple(  # type: ignore[return-value]
            math.floor((v - lo) / self.resolution_m)
            for v, lo in zip(p_world_m, self.bounds_min_m, strict=True)
        )

    def voxel_center(self, index: tuple[int, int, int]) -> Vec3:
        """World centre of a voxel: origin + (index + 0.5) * resolution."""
        return tuple(  # type: ignore[return-value]
            lo + (i + 0.5) * self.resolution_m
            for i, lo in zip(index, self.bounds_min_m, strict=True)
        )

    def in_bounds(self, p_world_m: Vec3) -> bool:
        """True when the point's voxel is inside the grid."""
        idx = self.voxel_of(p_world_m)
        return all(0 <= i < n for i, n in zip(idx, self.shape, strict=True))


@dataclass(frozen=True)
class PlannerSpec:
    """D*+ planner and assignment settings."""

    risk_radius_vox: int = 2
    """D*+ safety distance r, voxels (Chebyshev radius of the risk cube)."""
    unknown_cost: float = 10000.0
    """D*+ cost U of an unknown voxel; also scales the risk layer."""
    objective: Objective = "sum"
    """"sum" (Hungarian, the paper) or "bottleneck" (minimise the largest cost, then the sum)."""
    occupied: OccupiedMode = "impassable"
    """"impassable" (default) or "reference" (occupied voxels cost 2e9, as the C++ D*+)."""
    assignment: Assignment = "one-to-one"
    """"one-to-one" (the paper's Hungarian method) or "routes" (each vehicle a goal sequence)."""
    route_objective: RouteObjective = "sum"
    """Routes: "sum" (total flight time) or "makespan" (when the last route ends); the
    file's ``objective`` key when ``assignment = "routes"``."""
    time_limit_s: float = DEFAULT_ROUTE_TIME_LIMIT_S
    """Routes: how long the routing solver may search, seconds (a mission file that sets
    none gets default_route_time_limit_s of its goal count)."""


@dataclass(frozen=True)
class FlightSpec:
    """How the vehicles fly the assigned paths."""

    cruise_speed_mps: float = 1.0
    """Cruise speed along the path, m/s."""
    takeoff_alt_m: float = 1.0
    """Height above the start position of the take-off item, metres."""
    acceptance_radius_m: float = 0.4
    """A goal counts as reached within this distance (the paper's 0.4 m)."""
    timeout_s: float = 300.0
    """Give up on the flight after this much simulated time (routes: at least twice their
    predicted end plus 60 s), seconds."""
    reuse_vehicles: bool = False
    """Re-assignment may send vehicles that already reached their goal to unserved goals."""
    body_radius_m: float = 0.15
    """Radius of the sphere that models a vehicle's body for crash checks, metres."""
    separation_m: float = 1.0
    """Least distance kept between two vehicles' centres (planned and watched), metres."""
    at_goal: AtGoal = "land"
    """"land" at each goal (default) or "hover" there (then landed only where it is safe)."""
    battery_reserve: float = 0.2
    """Routes: fraction of each vehicle's endurance_s kept in reserve (never planned), 0..<1."""


@dataclass(frozen=True)
class SimSpec:
    """Disturbances of the simulator that flies this mission (all off by default)."""

    wind_mps: Vec3 = (0.0, 0.0, 0.0)
    """Mean wind (x east, y north, z up), m/s, acting through the plant's drag."""
    gust_mps: float = 0.0
    """Standard deviation of the gusts around the mean wind, m/s (0: no gusts)."""
    gps_noise_m: float = 0.0
    """Standard deviation of the noise on the reported position, metres (0: exact)."""
    seed: int = 0
    """Seed of the disturbances: the same seed flies the same gusts and noise."""
    avoidance: bool = False
    """The vehicles avoid each other onboard (their CA_ENABLE parameter): the simulator turns
    it on, and the ground station's live watch warns instead of holding one for another."""


@dataclass(frozen=True)
class Agent:
    """One UAV of the fleet."""

    id: str
    """Unique name of the agent, e.g. "A1"."""
    start_m: Vec3
    """Start position, world metres."""
    sysid: int | None = None
    """MAVLink system id of the vehicle flying this agent (None: in order, 1, 2, ...)."""
    capabilities: tuple[str, ...] = ()
    """Routes: what it carries (e.g. "camera"); a goal's ``requires`` must be among them."""
    cruise_speed_mps: float | None = None
    """Routes: its own cruise speed, m/s (None: [flight] cruise_speed_mps)."""
    endurance_s: float = math.inf
    """Routes: flight time its battery gives, seconds (inf: no limit)."""
    payload_kg: float = math.inf
    """Routes: what it can carry, kg (inf: no limit)."""
    return_to: ReturnMode = "start"
    """Routes: the file's ``return``: "start" (come back) or "stay" (at the last goal)."""


@dataclass(frozen=True)
class Goal:
    """One target position to serve."""

    id: str
    """Unique name of the goal, e.g. "T1"."""
    position_m: Vec3
    """Goal position, world metres."""
    service_s: float = 0.0
    """Routes: time spent at the goal (hover for an inspection), seconds."""
    requires: tuple[str, ...] = ()
    """Routes: capabilities the serving vehicle must have."""
    payload_kg: float = 0.0
    """Routes: payload taken from the serving vehicle's capacity, kg."""
    earliest_s: float = 0.0
    """Routes: service may not start before this, seconds after the fleet's start."""
    latest_s: float = math.inf
    """Routes: service must start by this, seconds after the fleet's start (inf: any time)."""
    assigned_to: str | None = None
    """One-to-one: only this agent may serve the goal (a labelled task), e.g. "A3"."""


@dataclass(frozen=True)
class Mission:
    """A whole mission file."""

    path: Path
    """The file this mission was loaded from."""
    world: WorldSpec
    """The known map."""
    planner: PlannerSpec
    """Planner and assignment settings."""
    flight: FlightSpec
    """Flight settings."""
    agents: tuple[Agent, ...]
    """The fleet."""
    goals: tuple[Goal, ...]
    """The targets."""
    name: str = ""
    """Optional human-readable name."""
    sim: SimSpec = field(default_factory=SimSpec)
    """Simulator disturbances ([sim] table; used by sitl-sim --mission and gcs fly's simulator)."""
    extra: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)
    """Reserved for tools; always empty from load_mission."""


def load_mission(path: str | Path) -> Mission:
    """Read and validate a mission file; raises MissionError on any problem."""
    from gcs.mission.parse import parse_mission

    p = Path(path)
    if p.is_dir():
        raise MissionError(str(p), "<file>", "is a directory, not a mission file")
    if not p.is_file():
        raise MissionError(str(p), "<file>", "no such file")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise MissionError(str(p), "<file>", f"not valid TOML: {exc}") from None
    except OSError as exc:
        raise MissionError(str(p), "<file>", f"cannot read: {exc.strerror}") from None
    return parse_mission(p, data)
