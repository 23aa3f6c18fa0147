"""Validation of the routing fields of a mission: goals' service, requirements, payloads and
time windows, agents' capabilities, speeds, endurance, capacities and return rule, and
``[planner] assignment``, ``objective`` and ``time_limit_s`` for routes.

They are read only with ``[planner] assignment = "routes"``: in a one-to-one mission (the
default, the paper's method) they are refused by name, so no file silently means something
the one-to-one planner does not do. Every error names the file, the field and the problem.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Any

from gcs.mission.spec import (
    DEFAULT_ROUTE_TIME_LIMIT_S,
    Agent,
    Goal,
    PlannerSpec,
    default_route_time_limit_s,
)

if TYPE_CHECKING:
    from gcs.mission.parse import ParseContext

AGENT_KEYS = frozenset({"capabilities", "cruise_speed_mps", "endurance_s", "payload_kg", "return"})
GOAL_KEYS = frozenset({"service_s", "requires", "payload_kg", "earliest_s", "latest_s"})
PLANNER_KEYS = frozenset({"assignment", "time_limit_s"})
MAX_TIME_LIMIT_S = 3600.0
"""Longest routing search a mission may ask for, seconds."""
ROUTES_ONLY = 'only with [planner] assignment = "routes"'


def planner_fields(ctx: ParseContext, t: dict[str, Any], objective: Any) -> dict[str, Any]:
    """``assignment``, the objective it allows, and ``time_limit_s``: PlannerSpec keywords."""
    assignment = t.get("assignment", "one-to-one")
    if assignment not in ("one-to-one", "routes"):
        raise ctx.fail(
            "planner.assignment", f'must be "one-to-one" or "routes", got {assignment!r}'
        )
    if assignment == "one-to-one":
        if "time_limit_s" in t:
            raise ctx.fail("planner.time_limit_s", ROUTES_ONLY)
        if objective not in ("sum", "bottleneck"):
            raise ctx.fail("planner.objective", f'must be "sum" or "bottleneck", got {objective!r}')
        return {"objective": objective}
    if objective not in ("sum", "makespan"):
        raise ctx.fail(
            "planner.objective", f'must be "sum" or "makespan" for routes, got {objective!r}'
        )
    limit = ctx.positive(t.get("time_limit_s", DEFAULT_ROUTE_TIME_LIMIT_S), "planner.time_limit_s")
    if limit > MAX_TIME_LIMIT_S:
        raise ctx.fail("planner.time_limit_s", f"must be <= {MAX_TIME_LIMIT_S:g} s, got {limit:g}")
    return {
        "objective": "sum",
        "assignment": "routes",
        "route_objective": objective,
        "time_limit_s": limit,
    }


def with_default_limit(planner: PlannerSpec, table: dict[str, Any], n_goals: int) -> PlannerSpec:
    """A routes planner whose file sets no ``time_limit_s``, with the default for its goals."""
    if planner.assignment != "routes" or "time_limit_s" in table:
        return planner
    return replace(planner, time_limit_s=default_route_time_limit_s(n_goals))


def _refuse_unless_routes(
    ctx: ParseContext, t: dict[str, Any], fld: str, keys: frozenset[str]
) -> None:
    for key in sorted(keys & set(t)):
        raise ctx.fail(f"{fld}.{key}", ROUTES_ONLY)


def _names(ctx: ParseContext, raw: Any, fld: str) -> tuple[str, ...]:
    if not isinstance(raw, list):
        raise ctx.fail(fld, f"must be a list of names, got {type(raw).__name__}")
    names = tuple(ctx.ident(v, f"{fld}[{i}]") for i, v in enumerate(raw))
    for i, n in enumerate(names):
        if n in names[:i]:
            raise ctx.fail(f"{fld}[{i}]", f"{n!r} is given twice")
    return names


def _non_negative(ctx: ParseContext, raw: Any, fld: str) -> float:
    v = ctx.number(raw, fld)
    if v < 0:
        raise ctx.fail(fld, f"must be >= 0, got {v:g}")
    return v


def agent_fields(ctx: ParseContext, t: dict[str, Any], fld: str, routes: bool) -> dict[str, Any]:
    """The routing fields of one ``[[agents]]`` table as Agent keywords."""
    if not routes:
        _refuse_unless_routes(ctx, t, fld, AGENT_KEYS)
        return {}
    out: dict[str, Any] = {}
    if "capabilities" in t:
        out["capabilities"] = _names(ctx, t["capabilities"], f"{fld}.capabilities")
    for key in ("cruise_speed_mps", "endurance_s", "payload_kg"):
        if key in t:
            out[key] = (
                ctx.positive(t[key], f"{fld}.{key}")
                if key != "payload_kg"
                else _non_negative(ctx, t[key], f"{fld}.{key}")
            )
    ret = t.get("return", "start")
    if ret not in ("start", "stay"):
        raise ctx.fail(f"{fld}.return", f'must be "start" or "stay", got {ret!r}')
    out["return_to"] = ret
    return out


def goal_fields(ctx: ParseContext, t: dict[str, Any], fld: str, routes: bool) -> dict[str, Any]:
    """The routing fields of one ``[[goals]]`` table as Goal keywords."""
    if not routes:
        _refuse_unless_routes(ctx, t, fld, GOAL_KEYS)
        return {}
    out: dict[str, Any] = {}
    if "requires" in t:
        out["requires"] = _names(ctx, t["requires"], f"{fld}.requires")
    for key in ("service_s", "payload_kg", "earliest_s"):
        if key in t:
            out[key] = _non_negative(ctx, t[key], f"{fld}.{key}")
    if "latest_s" in t:
        latest = _non_negative(ctx, t["latest_s"], f"{fld}.latest_s")
        if latest < out.get("earliest_s", 0.0):
            raise ctx.fail(
                f"{fld}.latest_s", f"is before earliest_s ({latest:g} < {out['earliest_s']:g})"
            )
        out["latest_s"] = latest
    return out


def check_requirements(
    ctx: ParseContext, agents: tuple[Agent, ...], goals: tuple[Goal, ...]
) -> None:
    """A goal may only require capabilities some agent has (a typo would leave it unserved)."""
    have = {c for a in agents for c in a.capabilities}
    for j, g in enumerate(goals):
        for k, need in enumerate(g.requires):
            if need not in have:
                known = ", ".join(sorted(have)) or "none"
                raise ctx.fail(
                    f"goals[{j}].requires[{k}]",
                    f"{need!r} is a capability of no agent (agents have: {known})",
                )
