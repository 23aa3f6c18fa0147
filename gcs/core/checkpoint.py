"""``state.json``: the checkpoint of a flight, rewritten atomically on every change, from which
``gcs fly --resume RUN_DIR`` goes on after the ground station died.

It holds how to reach the vehicles again (URLs, the embedded simulator's pid), the stage the
flight was in, each vehicle's goal, mission items and progress, the goals reached and every
re-assignment. Times are Unix seconds (monotonic clocks do not survive a process).
"""

from __future__ import annotations

import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

from gcs.core.fleet import FleetCore
from gcs.core.mission_build import mission_from_items
from gcs.core.monitor import VehicleRun
from gcs.core.reassign import Reassignment
from gcs.core.route_service import RouteService
from gcs.core.run_state import Phase, Standing
from gcs.errors import GcsError
from gcs.mission.items import MissionItem
from gcs.mission.spec import Goal
from gcs.planning.plan_types import PathPlan

STATE_VERSION = 1
STAGES = ("plan", "connect", "upload", "go", "fly", "ended")


class ResumeError(GcsError):
    """A run folder cannot be resumed (no checkpoint, finished, or vehicles disagree)."""


_TOP_KEYS: dict[str, type] = {
    "stage": str, "mission_path": str, "urls": list, "options": dict, "runs": dict,
    "reached_goals": list, "reassignments": list,
}  # fmt: skip
_OPTION_KEYS = (
    "connect", "speed", "port_offset", "allow_partial", "go_on_after_fault", "reassign",
    "lost_after_s", "mission_file", "signing_key_file",
)  # fmt: skip
_RUN_KEYS = (
    "sysid", "goal", "path", "items", "history", "started_unix_s", "mission_since_unix_s",
    "goal_reached", "goal_distance_m", "landed", "airborne", "crashed", "lost", "returned",
    "t_start_boot_s",
)  # fmt: skip


def validate_state(state: Any, where: Path) -> dict[str, Any]:
    """The checkpoint object if it has this version and every key resume reads; else a
    one-line ResumeError naming the file and the first missing or bad key."""

    def bad(what: str) -> ResumeError:
        return ResumeError(f"{where}: not a checkpoint gcs fly --resume can use: {what}")

    if not isinstance(state, dict):
        raise bad("not a JSON object")
    if "version" not in state:
        raise bad("missing key 'version' (written by an older gcs?)")
    if state["version"] != STATE_VERSION:
        raise bad(f"key 'version' is {state['version']!r}, not {STATE_VERSION}")
    for key, kind in _TOP_KEYS.items():
        if key not in state:
            raise bad(f"missing key {key!r}")
        if not isinstance(state[key], kind):
            raise bad(f"key {key!r} is not a JSON {_JSON_NAME[kind]}")
    if state["stage"] not in STAGES:
        raise bad(f"key 'stage' is {state['stage']!r}, not one of {', '.join(STAGES)}")
    for key in _OPTION_KEYS:
        if key not in state["options"]:
            raise bad(f"missing key 'options.{key}'")
    for aid, rec in state["runs"].items():
        if not isinstance(rec, dict):
            raise bad(f"key 'runs.{aid}' is not a JSON object")
        for key in _RUN_KEYS:
            if key not in rec:
                raise bad(f"missing key 'runs.{aid}.{key}'")
    sim = state.get("sim")
    if sim is not None and not (isinstance(sim, dict) and "pid" in sim and "log" in sim):
        raise bad("key 'sim' is not an object with 'pid' and 'log'")
    return state


_JSON_NAME: dict[type, str] = {str: "string", list: "array", dict: "object"}


def _offset() -> float:
    """Unix time less monotonic time, s."""
    return time.time() - time.monotonic()


def _unix(t_monotonic: float | None) -> float | None:
    return None if t_monotonic is None else t_monotonic + _offset()


def _monotonic(t_unix: float | None) -> float | None:
    return None if t_unix is None else t_unix - _offset()


def _path_json(path: PathPlan | None) -> dict[str, Any] | None:
    if path is None:
        return None
    return {
        "agent": path.agent, "goal": path.goal, "cost": path.cost,
        "waypoints_m": [list(p) for p in path.waypoints_m], "length_m": path.length_m,
        "min_clearance_m": path.min_clearance_m,
    }  # fmt: skip


def _run_json(run: VehicleRun) -> dict[str, Any]:
    return {
        "sysid": run.sysid,
        "goal": run.goal.id if run.goal else None,
        "path": _path_json(run.path),
        "items": [asdict(it) for it in run.mission.items] if run.mission else None,
        "history": [[goal, [asdict(it) for it in m.items]] for goal, m in run.history],
        "started_unix_s": _unix(run.started_wall_s),
        "mission_since_unix_s": _unix(run.mission_since_wall_s),
        "goal_reached": run.goal_reached,
        "goal_distance_m": run.goal_distance_m,
        "landed": run.landed,
        "airborne": run.airborne,
        "crashed": run.crashed,
        "lost": run.lost,
        "returned": run.returned,
        "held": run.held,
        "t_start_boot_s": run.t_start_boot_s,
    }


def state_json(core: FleetCore, stage: str, context: dict[str, Any]) -> dict[str, Any]:
    """The checkpoint object (``context``: how to reconnect: urls, sim pid, options)."""
    return {
        "version": STATE_VERSION,
        "stage": stage,
        "updated_unix_s": time.time(),
        **context,
        "reached_goals": sorted(core.reached_goals),
        "runs": {aid: _run_json(run) for aid, run in core.runs.items()},
        "reassignments": [r.to_json() for r in core.reassignments],
        **_routes_json(core),
    }


def _routes_json(core: FleetCore) -> dict[str, Any]:
    """A routes mission's part: the served goals and every route's stops, the re-routings,
    and the routes' predicted end (what the flight's time limit is made from)."""
    routes = core.route_service
    if routes is None:
        return {}
    return {
        "routes": routes.to_json(lambda t: _unix(t) or 0.0),
        "reroutes": list(core.reroutes),
        "routes_end_s": core.routes_end_s,
    }


def items_of(data: list[dict[str, Any]]) -> tuple[MissionItem, ...]:
    """Mission items from their JSON form."""
    return tuple(
        MissionItem(**{**d, "params": tuple(d["params"])})  # type: ignore[arg-type]
        for d in data
    )


def restore(core: FleetCore, state: dict[str, Any], where: Path = Path("state.json")) -> None:
    """Put the recorded goals, missions and progress back into a fresh fleet core (a value
    of the wrong shape: one-line ResumeError naming ``where``)."""
    try:
        _restore(core, state)
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
        what = f"missing key {exc}" if isinstance(exc, KeyError) else f"{type(exc).__name__}: {exc}"
        raise ResumeError(f"{where}: not a checkpoint gcs fly --resume can use: {what}") from None


def _restore(core: FleetCore, state: dict[str, Any]) -> None:
    geo = core.mission.world.geo_origin
    goals = {g.id: g for g in core.mission.goals}
    if "routes" in state:
        core.route_service = RouteService.from_json(state["routes"], lambda t: t - _offset())
        core.reroutes = [str(r) for r in state["reroutes"]]
        core.routes_end_s = float(state["routes_end_s"])
    for aid, rec in state["runs"].items():
        run = core.runs.get(aid)
        if run is None:
            raise ResumeError(f"state.json names agent {aid!r}, which the mission does not have")
        z0 = run.agent.start_m[2]
        for goal, items in rec["history"]:
            run.history.append((goal, mission_from_items(aid, goal, items_of(items), geo, z0)))
        if rec["items"] is not None and rec["goal"] is not None:
            m = mission_from_items(aid, rec["goal"], items_of(rec["items"]), geo, z0)
            run.mission = m
            home = core.route_service is not None and rec["goal"] not in goals
            run.goal = Goal(rec["goal"], m.goal_m) if home else goals[rec["goal"]]
            p = rec["path"]
            if p is not None:
                way = tuple(tuple(w) for w in p["waypoints_m"])
                run.path = PathPlan(p["agent"], p["goal"], p["cost"], (), way,  # type: ignore[arg-type]
                                    p["length_m"], p["min_clearance_m"])  # fmt: skip
        run.started_wall_s = _monotonic(rec["started_unix_s"])
        run.mission_since_wall_s = _monotonic(rec["mission_since_unix_s"])
        marks = {
            Standing.CRASHED: rec["crashed"], Standing.LOST: rec["lost"],
            Standing.RETURNED: rec["returned"],
            Standing.HELD: rec.get("held", rec["returned"]),  # older checkpoints: returned = held
        }  # fmt: skip
        standing = Standing.ACTIVE
        for mark, on in marks.items():
            standing = standing.with_(mark, bool(on))
        run.restore_state(Phase.of(rec["airborne"], rec["goal_reached"], rec["landed"]), standing)
        run.t_start_boot_s = rec["t_start_boot_s"]
        if rec["goal_distance_m"] is not None:
            run.goal_distance_m = rec["goal_distance_m"]
    core.reached_goals = set(state["reached_goals"])
    core.reassignments = [
        Reassignment(**{**r, "unserved_goals": tuple(r["unserved_goals"])})
        for r in state["reassignments"]
    ]
