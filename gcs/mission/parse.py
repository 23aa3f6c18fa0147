"""Validation of a mission's TOML tables into the dataclasses of :mod:`gcs.mission.spec`."""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Any

from gcs.errors import MissionError
from gcs.mission import route_fields
from gcs.mission.spec import (
    DEFAULT_ORIGIN_LLA,
    Agent,
    Box,
    Cylinder,
    FlightSpec,
    Goal,
    Mission,
    Obstacle,
    PlannerSpec,
    SimSpec,
    Vec3,
    WorldSpec,
)

MAX_VOXELS = 500_000_000
"""Largest grid a mission may ask for (voxel ids must fit the search's int32 heap)."""
PLANNER_BYTES_PER_VOXEL = 64
"""Memory the planner may use per voxel (world, risk layer, search state): the bench target."""
MAX_ORIGIN_LAT_DEG = 89.9
"""Origins nearer a pole are refused: the local frame's north is undefined at a pole."""


def max_voxels() -> int:
    """The largest grid this machine can plan: MAX_VOXELS, or less when memory is smaller."""
    try:
        phys_bytes = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return MAX_VOXELS
    return int(min(MAX_VOXELS, 0.8 * phys_bytes / PLANNER_BYTES_PER_VOXEL))


MAX_RISK_RADIUS_VOX = 32
"""Largest D*+ safety distance r, voxels (the risk cube has (2r+1)^3 cells per obstacle)."""

ID_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,31}")
"""Agent and goal ids: printable, safe as file names (they name .plan, .tlog files), <= 32."""

_TOP_KEYS = {"name", "world", "planner", "flight", "agents", "goals", "sim"}
_SIM_KEYS = {"wind_mps", "gust_mps", "gps_noise_m", "seed", "avoidance"}
_WORLD_KEYS = {"bounds_min_m", "bounds_max_m", "resolution_m", "origin_lla", "map", "obstacles"}
_PLANNER_KEYS = {"risk_radius_vox", "unknown_cost", "objective", "occupied"}
_PLANNER_KEYS |= route_fields.PLANNER_KEYS
_FLIGHT_KEYS = {
    "cruise_speed_mps",
    "takeoff_alt_m",
    "acceptance_radius_m",
    "timeout_s",
    "reuse_vehicles",
    "body_radius_m",
    "separation_m",
    "at_goal",
    "battery_reserve",
}


class ParseContext:
    """Carries the file path so every error names it."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def fail(self, fld: str, problem: str) -> MissionError:
        return MissionError(str(self.path), fld, problem)

    def table(self, value: Any, fld: str, allowed: set[str]) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(fld, f"must be a table, got {type(value).__name__}")
        unknown = sorted(set(value) - allowed)
        if unknown:
            raise self.fail(f"{fld}.{unknown[0]}" if fld else unknown[0], "unknown key")
        return value

    def number(self, value: Any, fld: str) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(fld, f"must be a number, got {type(value).__name__}")
        if not math.isfinite(value):
            raise self.fail(fld, "must be finite")
        return float(value)

    def positive(self, value: Any, fld: str) -> float:
        v = self.number(value, fld)
        if v <= 0:
            raise self.fail(fld, f"must be > 0, got {v:g}")
        return v

    def vec(self, value: Any, fld: str, n: int) -> tuple[float, ...]:
        if not isinstance(value, list):
            raise self.fail(fld, f"must be a list of {n} numbers, got {type(value).__name__}")
        if len(value) != n:
            raise self.fail(fld, f"must have {n} numbers, got {len(value)}")
        return tuple(self.number(v, f"{fld}[{i}]") for i, v in enumerate(value))

    def vec3(self, value: Any, fld: str) -> Vec3:
        x, y, z = self.vec(value, fld, 3)
        return (x, y, z)

    def string(self, value: Any, fld: str) -> str:
        if not isinstance(value, str) or not value:
            raise self.fail(fld, "must be a non-empty string")
        return value

    def ident(self, value: Any, fld: str) -> str:
        text = self.string(value, fld)
        if not ID_PATTERN.fullmatch(text):
            shown = repr(text[:40]) + ("..." if len(text) > 40 else "")
            raise self.fail(
                fld,
                f"{shown} is not a valid id: 1 to 32 of A-Z a-z 0-9 _ . - (starting with a "
                "letter or digit)",
            )
        return text

    def required(self, table: dict[str, Any], key: str, fld: str) -> Any:
        if key not in table:
            raise self.fail(f"{fld}.{key}" if fld else key, "missing")
        return table[key]


def parse_mission(path: Path, data: dict[str, Any]) -> Mission:
    """Validate the parsed TOML of a mission file."""
    ctx = ParseContext(path)
    ctx.table(data, "", _TOP_KEYS)
    world = _world(ctx, ctx.required(data, "world", ""))
    planner = _planner(ctx, data.get("planner", {}))
    flight = _flight(ctx, data.get("flight", {}))
    routes = planner.assignment == "routes"
    agents = _agents(ctx, data.get("agents", []), world, routes)
    goals = _goals(ctx, data.get("goals", []), world, routes)
    planner = route_fields.with_default_limit(planner, data.get("planner", {}), len(goals))
    route_fields.check_requirements(ctx, agents, goals)
    _check_pins(ctx, agents, goals)
    if not agents:
        raise ctx.fail("agents", "at least one agent is needed")
    if not goals:
        raise ctx.fail("goals", "at least one goal is needed")
    _no_shared_voxel(ctx, world, agents, goals)
    name, sim = ctx.string(data.get("name", path.stem), "name"), _sim(ctx, data.get("sim", {}))
    return Mission(path, world, planner, flight, agents, goals, name, sim)


def _world(ctx: ParseContext, raw: Any) -> WorldSpec:
    t = ctx.table(raw, "world", _WORLD_KEYS)
    lo = ctx.vec3(ctx.required(t, "bounds_min_m", "world"), "world.bounds_min_m")
    hi = ctx.vec3(ctx.required(t, "bounds_max_m", "world"), "world.bounds_max_m")
    for axis, (a, b) in enumerate(zip(lo, hi, strict=True)):
        if b <= a:
            raise ctx.fail(
                f"world.bounds_max_m[{axis}]", f"must be greater than bounds_min_m ({b:g} <= {a:g})"
            )
    res = ctx.positive(ctx.required(t, "resolution_m", "world"), "world.resolution_m")
    n_vox = math.prod(max(1, round((b - a) / res)) for a, b in zip(lo, hi, strict=True))
    cap = max_voxels()
    if n_vox > cap:
        why = "the search's limit" if cap == MAX_VOXELS else "what this machine's memory can plan"
        raise ctx.fail(
            "world.resolution_m",
            f"the bounds at {res:g} m make {n_vox:.3g} voxels, more than {cap:.3g} ({why}, "
            f"{PLANNER_BYTES_PER_VOXEL} B per voxel)",
        )
    lla = ctx.vec3(t.get("origin_lla", list(DEFAULT_ORIGIN_LLA)), "world.origin_lla")
    if not (-MAX_ORIGIN_LAT_DEG <= lla[0] <= MAX_ORIGIN_LAT_DEG and -180.0 <= lla[1] <= 180.0):
        raise ctx.fail(
            "world.origin_lla",
            f"latitude must be in [-{MAX_ORIGIN_LAT_DEG:g}, {MAX_ORIGIN_LAT_DEG:g}] (north is "
            "undefined at a pole), longitude in [-180, 180]",
        )
    map_path = _map_path(ctx, t.get("map"))
    raw_obs = t.get("obstacles", [])
    if not isinstance(raw_obs, list):
        raise ctx.fail("world.obstacles", "must be an array of tables ([[world.obstacles]])")
    obstacles = tuple(_obstacle(ctx, o, f"world.obstacles[{i}]") for i, o in enumerate(raw_obs))
    return WorldSpec(lo, hi, res, lla, map_path, obstacles)


def _map_path(ctx: ParseContext, raw: Any) -> Path | None:
    if raw is None:
        return None
    p = Path(ctx.string(raw, "world.map"))
    if not p.is_absolute():
        p = ctx.path.parent / p
    if not p.exists():
        raise ctx.fail("world.map", f"map file {p} does not exist")
    if not p.is_file():
        raise ctx.fail("world.map", f"{p} is not a regular file (a directory, FIFO or device)")
    with p.open("rb") as fh:
        head = fh.read(64)
    if not head.startswith(b"# Octomap OcTree binary file"):
        raise ctx.fail("world.map", f"{p} is not an OctoMap binary (.bt) file")
    return p


def _obstacle(ctx: ParseContext, raw: Any, fld: str) -> Obstacle:
    if not isinstance(raw, dict):
        raise ctx.fail(fld, "must be a table")
    kind = raw.get("kind")
    if kind == "box":
        t = ctx.table(raw, fld, {"kind", "min_m", "max_m"})
        lo = ctx.vec3(ctx.required(t, "min_m", fld), f"{fld}.min_m")
        hi = ctx.vec3(ctx.required(t, "max_m", fld), f"{fld}.max_m")
        for axis, (a, b) in enumerate(zip(lo, hi, strict=True)):
            if b < a:
                raise ctx.fail(f"{fld}.max_m[{axis}]", f"is below min_m ({b:g} < {a:g})")
        return Box(lo, hi)
    if kind == "cylinder":
        t = ctx.table(raw, fld, {"kind", "center_m", "radius_m", "z_m"})
        cx, cy = ctx.vec(ctx.required(t, "center_m", fld), f"{fld}.center_m", 2)
        radius = ctx.positive(ctx.required(t, "radius_m", fld), f"{fld}.radius_m")
        z0, z1 = ctx.vec(ctx.required(t, "z_m", fld), f"{fld}.z_m", 2)
        if z1 < z0:
            raise ctx.fail(f"{fld}.z_m", f"top is below bottom ({z1:g} < {z0:g})")
        return Cylinder((cx, cy), radius, (z0, z1))
    raise ctx.fail(f"{fld}.kind", f'must be "box" or "cylinder", got {kind!r}')


def _planner(ctx: ParseContext, raw: Any) -> PlannerSpec:
    t = ctx.table(raw, "planner", _PLANNER_KEYS)
    d = PlannerSpec()
    r = t.get("risk_radius_vox", d.risk_radius_vox)
    if isinstance(r, bool) or not isinstance(r, int) or not 0 <= r <= MAX_RISK_RADIUS_VOX:
        raise ctx.fail("planner.risk_radius_vox", f"must be an integer in 0..{MAX_RISK_RADIUS_VOX}")
    u = ctx.number(t.get("unknown_cost", d.unknown_cost), "planner.unknown_cost")
    if u < 1.0:
        raise ctx.fail(
            "planner.unknown_cost",
            f"must be >= 1 (a free voxel costs 1; unknown space cheaper than free space "
            f"breaks the search's admissible heuristic), got {u:g}",
        )
    routing = route_fields.planner_fields(ctx, t, t.get("objective", d.objective))
    occupied = t.get("occupied", d.occupied)
    if occupied not in ("impassable", "reference"):
        raise ctx.fail("planner.occupied", f'must be "impassable" or "reference", got {occupied!r}')
    return PlannerSpec(r, u, occupied=occupied, **routing)


def _flight(ctx: ParseContext, raw: Any) -> FlightSpec:
    t = ctx.table(raw, "flight", _FLIGHT_KEYS)
    d = FlightSpec()
    reuse = t.get("reuse_vehicles", d.reuse_vehicles)
    if not isinstance(reuse, bool):
        raise ctx.fail("flight.reuse_vehicles", "must be true or false")
    return FlightSpec(
        cruise_speed_mps=ctx.positive(
            t.get("cruise_speed_mps", d.cruise_speed_mps), "flight.cruise_speed_mps"
        ),
        takeoff_alt_m=ctx.positive(t.get("takeoff_alt_m", d.takeoff_alt_m), "flight.takeoff_alt_m"),
        acceptance_radius_m=ctx.positive(
            t.get("acceptance_radius_m", d.acceptance_radius_m), "flight.acceptance_radius_m"
        ),
        timeout_s=ctx.positive(t.get("timeout_s", d.timeout_s), "flight.timeout_s"),
        reuse_vehicles=reuse,
        body_radius_m=ctx.positive(t.get("body_radius_m", d.body_radius_m), "flight.body_radius_m"),
        separation_m=ctx.positive(t.get("separation_m", d.separation_m), "flight.separation_m"),
        at_goal=_at_goal(ctx, t.get("at_goal", d.at_goal)),
        battery_reserve=_reserve(ctx, t.get("battery_reserve", d.battery_reserve)),
    )


def _reserve(ctx: ParseContext, raw: Any) -> float:
    value = ctx.number(raw, "flight.battery_reserve")
    if not 0.0 <= value < 1.0:
        raise ctx.fail("flight.battery_reserve", f"must be a fraction in [0, 1), got {value:g}")
    return value


def _at_goal(ctx: ParseContext, raw: Any) -> Any:
    if raw not in ("land", "hover"):
        raise ctx.fail("flight.at_goal", f'must be "land" or "hover", got {raw!r}')
    return raw


def _sim(ctx: ParseContext, raw: Any) -> SimSpec:
    t = ctx.table(raw, "sim", _SIM_KEYS)
    d = SimSpec()
    wind = ctx.vec3(t.get("wind_mps", list(d.wind_mps)), "sim.wind_mps")
    gust = ctx.number(t.get("gust_mps", d.gust_mps), "sim.gust_mps")
    noise = ctx.number(t.get("gps_noise_m", d.gps_noise_m), "sim.gps_noise_m")
    for fld, v in (("sim.gust_mps", gust), ("sim.gps_noise_m", noise)):
        if v < 0:
            raise ctx.fail(fld, f"must be >= 0, got {v:g}")
    seed = t.get("seed", d.seed)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**32:
        raise ctx.fail("sim.seed", "must be an integer in 0..2**32-1")
    avoidance = t.get("avoidance", d.avoidance)
    if not isinstance(avoidance, bool):
        raise ctx.fail("sim.avoidance", "must be true or false")
    return SimSpec(wind, gust, noise, seed, avoidance)


def _agents(ctx: ParseContext, raw: Any, world: WorldSpec, routes: bool) -> tuple[Agent, ...]:
    items = _array_of_tables(ctx, raw, "agents")
    agents: list[Agent] = []
    for i, t in enumerate(items):
        fld = f"agents[{i}]"
        ctx.table(t, fld, {"id", "start_m", "sysid"} | route_fields.AGENT_KEYS)
        aid = ctx.ident(ctx.required(t, "id", fld), f"{fld}.id")
        start = ctx.vec3(ctx.required(t, "start_m", fld), f"{fld}.start_m")
        sysid = t.get("sysid")
        if sysid is not None and (
            isinstance(sysid, bool) or not isinstance(sysid, int) or not 1 <= sysid <= 255
        ):
            raise ctx.fail(f"{fld}.sysid", "must be an integer in 1..255")
        _check_point(ctx, world, start, f"{fld}.start_m", aid)
        agents.append(Agent(aid, start, sysid, **route_fields.agent_fields(ctx, t, fld, routes)))
    _unique(ctx, [a.id for a in agents], "agents", "id")
    _unique(ctx, [a.sysid for a in agents if a.sysid is not None], "agents", "sysid")
    return tuple(agents)


def _goals(ctx: ParseContext, raw: Any, world: WorldSpec, routes: bool) -> tuple[Goal, ...]:
    items = _array_of_tables(ctx, raw, "goals")
    goals: list[Goal] = []
    for i, t in enumerate(items):
        fld = f"goals[{i}]"
        ctx.table(t, fld, {"id", "position_m", "assigned_to"} | route_fields.GOAL_KEYS)
        gid = ctx.ident(ctx.required(t, "id", fld), f"{fld}.id")
        pos = ctx.vec3(ctx.required(t, "position_m", fld), f"{fld}.position_m")
        _check_point(ctx, world, pos, f"{fld}.position_m", gid)
        pin = t.get("assigned_to")
        if pin is not None:
            if routes:
                why = 'is for "one-to-one" missions; on routes give the goal a requires = [...]'
                raise ctx.fail(f"{fld}.assigned_to", f"{why} that only that agent has")
            pin = ctx.ident(pin, f"{fld}.assigned_to")
        route = route_fields.goal_fields(ctx, t, fld, routes)
        goals.append(Goal(gid, pos, **route, assigned_to=pin))
    _unique(ctx, [g.id for g in goals], "goals", "id")
    return tuple(goals)


def _check_pins(ctx: ParseContext, agents: tuple[Agent, ...], goals: tuple[Goal, ...]) -> None:
    """Every ``assigned_to`` names an agent, and no agent is given two goals (one-to-one)."""
    names = [a.id for a in agents]
    pinned: dict[str, int] = {}
    for i, g in enumerate(goals):
        if g.assigned_to is None:
            continue
        fld = f"goals[{i}].assigned_to"
        if g.assigned_to not in names:
            shown = ", ".join(names[:8]) + (", ..." if len(names) > 8 else "")
            raise ctx.fail(fld, f"{g.assigned_to!r} is not an agent of this mission ({shown})")
        if g.assigned_to in pinned:
            other = goals[pinned[g.assigned_to]].id
            raise ctx.fail(fld, f"{g.assigned_to} is already assigned {other} "
                           "(one-to-one: one goal per agent)")  # fmt: skip
        pinned[g.assigned_to] = i


def _array_of_tables(ctx: ParseContext, raw: Any, fld: str) -> list[Any]:
    if not isinstance(raw, list):
        raise ctx.fail(fld, f"must be an array of tables ([[{fld}]])")
    return raw


def _unique(ctx: ParseContext, values: list[Any], fld: str, key: str) -> None:
    seen: dict[Any, int] = {}
    for i, v in enumerate(values):
        if v in seen:
            raise ctx.fail(f"{fld}[{i}].{key}", f"duplicate {key} {v!r} (also {fld}[{seen[v]}])")
        seen[v] = i


def _check_point(ctx: ParseContext, world: WorldSpec, p: Vec3, fld: str, owner: str) -> None:
    """A start or goal must be inside the bounds and not in an obstacle voxel."""
    idx = world.voxel_of(p)
    if not world.in_bounds(p):
        raise ctx.fail(fld, f"{owner} at {list(p)} is outside the world bounds (voxel {list(idx)})")
    centre = world.voxel_center(idx)
    for k, obs in enumerate(world.obstacles):
        if obs.contains(centre):
            raise ctx.fail(
                fld, f"{owner} is inside an obstacle (world.obstacles[{k}]) at voxel {list(idx)}"
            )


def _no_shared_voxel(
    ctx: ParseContext, world: WorldSpec, agents: tuple[Agent, ...], goals: tuple[Goal, ...]
) -> None:
    """A start and a goal in the same voxel are rejected, as the reference D*+ does."""
    starts = {world.voxel_of(a.start_m): (i, a.id) for i, a in enumerate(agents)}
    for j, g in enumerate(goals):
        hit = starts.get(world.voxel_of(g.position_m))
        if hit is not None:
            raise ctx.fail(
                f"goals[{j}].position_m",
                f"{g.id} is in the same voxel {list(world.voxel_of(g.position_m))} as the start "
                f"of {hit[1]} (agents[{hit[0]}]): nothing to plan",
            )
