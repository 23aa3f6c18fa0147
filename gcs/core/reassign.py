"""Live re-assignment: when a vehicle is lost or crashes (or one is freed), the goals not yet
reached are assigned again, from where the vehicles are now, and flown on without landing.

Who can take a goal: vehicles flying to a goal they have not reached (they keep flying while
the planner runs), spare vehicles on the ground that never had a goal, and, when the
mission's ``flight.reuse_vehicles`` is true, vehicles that reached their goal and landed
(they take off again). Never a lost vehicle, even one heard again (it is held), nor a
crashed one. The planner is the same as ``gcs plan``: D*+ costs from the current positions
to every open goal, then the Hungarian method; goals left over stay unserved (reported).

The new missions are deconflicted like a first plan (:mod:`gcs.planning.deconflict`): every other
vehicle is an obstacle, where it is (held, lost but still flying, waiting, landed, a wreck)
or along the rest of its mission (one flying on to its goal), and the re-assigned vehicles
get start delays (in the air: a NAV_DELAY hold where they are) or re-planned paths. A
vehicle flying on to the same goal gets a new mission only when its schedule changed.

Everything here is a function of a :class:`FleetView` (the runs, the vehicles' snapshots,
the goals reached, the mission and its world): no link, no I/O, no fleet core internals.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Protocol

from gcs.core import events as ev
from gcs.core.mission_build import VehicleMission, build_continuation_mission
from gcs.core.monitor import VehicleRun
from gcs.errors import GcsError
from gcs.mission.spec import Mission, Objective, Vec3
from gcs.planning.deconflict.predict import FlightLegs
from gcs.planning.plan_types import PlanResult
from gcs.planning.world import VoxelWorld

if TYPE_CHECKING:  # a type only: re-assignment reads snapshots, it does no I/O
    from gcs.link.vehicle_state import VehicleSnapshot

FULL_MATRIX_MAX_PAIRS = 400
"""Exact costs of every pair up to this many pairs; lazy (bounded) evaluation above."""
OPERATOR_REPLAN = "operator re-plan"
"""The reason recorded when the operator asks for a re-plan (the TUI's R)."""


@dataclass(frozen=True)
class Reassignment:
    """One re-assignment, as the report and the run folder record it."""

    t_unix_s: float
    t_sim_s: float | None
    reason: str
    old_assignment: dict[str, str]
    new_assignment: dict[str, str]
    costs: dict[str, float]
    total_cost: float
    unserved_goals: tuple[str, ...]
    plan_s: float
    plan: PlanResult | None = None
    uploaded: dict[str, bool] = field(default_factory=dict)
    """Agent -> whether its new mission was uploaded and started (vehicles given one)."""
    failed: dict[str, str] = field(default_factory=dict)
    """Agent -> "goal: error" of each new mission that could not be uploaded or started:
    that vehicle is held and is not in ``new_assignment`` (nor ``costs``)."""

    def flown(self, uploaded: dict[str, bool], failed: dict[str, str]) -> Reassignment:
        """This re-assignment as it was flown: the failed vehicles dropped from the new
        assignment and the costs (kept in ``failed``), the upload results recorded."""
        new = {a: g for a, g in self.new_assignment.items() if a not in failed}
        costs = {a: c for a, c in self.costs.items() if a in new}
        left = [g for g in self.new_assignment.values() if g not in new.values()]
        return replace(
            self, new_assignment=new, costs=costs, total_cost=float(sum(costs.values())),
            unserved_goals=self.unserved_goals + tuple(left), uploaded=dict(uploaded),
            failed=dict(failed),
        )  # fmt: skip

    def to_json(self) -> dict[str, Any]:
        """The record of report.json / state.json."""
        return {
            "t_unix_s": round(self.t_unix_s, 3),
            "t_sim_s": self.t_sim_s,
            "reason": self.reason,
            "old_assignment": dict(self.old_assignment),
            "new_assignment": dict(self.new_assignment),
            "costs": dict(self.costs),
            "total_cost": self.total_cost,
            "unserved_goals": list(self.unserved_goals),
            "plan_s": round(self.plan_s, 3),
            "uploaded": dict(self.uploaded),
            "failed": dict(self.failed),
        }

    def event(self) -> ev.Reassigned:
        """The journal event."""
        return ev.Reassigned(
            reason=self.reason, t_sim_s=self.t_sim_s, old_assignment=dict(self.old_assignment),
            new_assignment=dict(self.new_assignment), costs=dict(self.costs),
            total_cost=self.total_cost, unserved_goals=self.unserved_goals, plan_s=self.plan_s,
            t_unix_s=self.t_unix_s, uploaded=dict(self.uploaded), failed=dict(self.failed),
        )  # fmt: skip


@dataclass(frozen=True)
class FleetView:
    """What re-assignment reads of a flight, at one moment."""

    mission: Mission
    world: VoxelWorld
    runs: Mapping[str, VehicleRun]
    snapshots: Mapping[int, VehicleSnapshot]
    """System id -> newest snapshot, of every vehicle heard."""
    reached_goals: frozenset[str]

    def snapshot(self, run: VehicleRun) -> VehicleSnapshot | None:
        """The run's vehicle's snapshot (None: never heard)."""
        return self.snapshots.get(run.sysid)


class HasFleetView(Protocol):
    """Anything that shows its flight as a FleetView (the fleet core)."""

    def fleet_view(self) -> FleetView:
        """The flight as it is now."""
        ...


Fleet = FleetView | HasFleetView


def view_of(fleet: Fleet) -> FleetView:
    """The view itself, or the view a fleet core shows now."""
    return fleet if isinstance(fleet, FleetView) else fleet.fleet_view()


def full_matrix_for(n_agents: int, n_goals: int) -> bool:
    """Exact costs of every pair for small problems (as ``gcs plan`` decides)."""
    return n_agents * n_goals <= FULL_MATRIX_MAX_PAIRS


def is_flying_to_goal(run: VehicleRun) -> bool:
    """Flying its mission towards a goal it has not reached yet."""
    return (
        run.assigned
        and run.started_wall_s is not None
        and not (run.finished or run.goal_reached or run.returned or run.held)
    )


def is_free(run: VehicleRun, reuse: bool) -> bool:
    """On the ground and free to take a goal: a spare, or (reuse) done with its own."""
    if run.lost or run.crashed or run.returned or run.held:
        return False
    spare = not run.assigned and not run.history
    done = run.assigned and run.goal_reached and run.landed
    return spare or (reuse and done)


def open_goals(fleet: Fleet) -> list[str]:
    """Goals of the mission not reached yet, in mission order."""
    view = view_of(fleet)
    return [g.id for g in view.mission.goals if g.id not in view.reached_goals]


def unserved_goals(fleet: Fleet) -> list[str]:
    """Open goals no active vehicle flies to."""
    view = view_of(fleet)
    flown = {r.goal.id for r in view.runs.values() if r.goal and is_flying_to_goal(r)}
    return [g for g in open_goals(view) if g not in flown]


def candidates(fleet: Fleet, *, include_flying: bool) -> dict[str, Vec3]:
    """Agent id -> current position of the vehicles that may take a goal."""
    view = view_of(fleet)
    reuse = view.mission.flight.reuse_vehicles
    out: dict[str, Vec3] = {}
    for aid, run in view.runs.items():
        snap = view.snapshot(run)
        if snap is None:
            continue
        if not (is_free(run, reuse) or (include_flying and is_flying_to_goal(run))):
            continue
        if snap.p_world_m is not None:
            out[aid] = snap.p_world_m
    return out


def replan(
    fleet: Fleet,
    reason: str,
    *,
    include_flying: bool = True,
    objective: Objective | None = None,
    refresh: Callable[[], FleetView] | None = None,
) -> Reassignment | None:
    """Plan the open goals for the candidate vehicles (with the mission's objective unless
    one is given) and deconflict the new paths; None when there is nothing to do.

    ``refresh``: the flight as it is once the planner is done (the vehicles fly on while it
    runs), which the deconfliction reads; None: the same view. Raises GcsError when
    planning fails (a vehicle inside an obstacle's voxel, ...).
    """
    from gcs.planning.plan import plan_mission

    view = view_of(fleet)
    goals = open_goals(view) if include_flying else unserved_goals(view)
    starts = candidates(view, include_flying=include_flying)
    if not goals or not starts:
        return None
    t0 = time.monotonic()
    mission = view.mission
    if objective is not None:
        mission = replace(mission, planner=replace(mission.planner, objective=objective))
    plan = plan_mission(
        mission,
        full_matrix=full_matrix_for(len(starts), len(goals)),
        starts_m=starts,
        agent_ids=list(starts),
        goal_ids=goals,
        world=view.world,
        allow_partial=True,
    )
    if plan.paths:
        plan = deconflict_replan(refresh() if refresh is not None else view, plan, starts)
    plan_s = time.monotonic() - t0
    if not plan.paths:
        return None
    runs = view.runs
    old = {a: r.goal.id for a, r in runs.items() if r.goal and not r.goal_reached}
    new = {aid: p.goal for aid, p in plan.paths.items()}
    boot = [r.last_boot_s for r in runs.values() if r.last_boot_s is not None]
    return Reassignment(
        t_unix_s=time.time(),
        t_sim_s=max(boot) if boot else None,
        reason=reason,
        old_assignment=old,
        new_assignment=new,
        costs={aid: float(p.cost) for aid, p in plan.paths.items()},
        total_cost=float(sum(p.cost for p in plan.paths.values())),
        unserved_goals=tuple(g for g in goals if g not in new.values()),
        plan_s=plan_s,
        plan=plan,
    )


def rest_of_mission(view: FleetView, run: VehicleRun, p_m: Vec3, seq: int) -> FlightLegs | None:
    """The legs a vehicle still flies of its current mission, from where it is."""
    from gcs.planning.deconflict.schedule import land_z_m

    m = run.mission
    if m is None:
        return None
    rest = m.route_m[max(seq, 0) : m.goal_seq + 1] or (m.goal_m,)
    land_z = land_z_m(view.world, view.mission, m.goal_m, run.agent.start_m)
    lands = len(m.items) - 1 > m.goal_seq  # a landing item after the goal
    return FlightLegs(run.agent.id, p_m, tuple(rest), None, land_z, lands=lands)


def deconflict_replan(fleet: Fleet, plan: PlanResult, starts: dict[str, Vec3]) -> PlanResult:
    """The re-assignment's paths with a schedule that keeps clear of every other vehicle
    heard (one never heard is nowhere known, and no obstacle)."""
    from gcs.planning.deconflict.schedule import deconflict_paths

    view = view_of(fleet)
    airborne: set[str] = set()
    parked: dict[str, Vec3] = {}
    fixed: dict[str, FlightLegs] = {}
    for aid, run in view.runs.items():
        snap = view.snapshot(run)
        if snap is None or snap.p_world_m is None:
            continue
        if aid in starts:
            if not snap.on_ground:
                airborne.add(aid)
            continue
        flying_on = is_flying_to_goal(run) and not snap.on_ground and not run.lost
        rest = rest_of_mission(view, run, snap.p_world_m, snap.mission_seq) if flying_on else None
        if rest is not None:
            fixed[aid] = rest
        else:
            parked[aid] = snap.p_world_m
    world, mission = view.world, view.mission
    dec = deconflict_paths(
        mission, world, world.cell_costs(mission.planner), plan.paths,
        starts, airborne=frozenset(airborne), parked_m=parked, fixed=fixed,
    )  # fmt: skip
    return replace(plan, paths=dec.paths, deconfliction=dec)


def rescheduled(re: Reassignment, aid: str) -> bool:
    """The re-assignment's deconfliction changed this vehicle's schedule or path."""
    dec = re.plan.deconfliction if re.plan is not None else None
    if dec is None:
        return False
    return any(c.agent == aid for c in dec.changes)


def continuation_missions(fleet: Fleet, re: Reassignment) -> dict[str, tuple[VehicleMission, bool]]:
    """New missions of the vehicles whose goal changed: agent -> (mission, airborne)."""
    assert re.plan is not None
    view = view_of(fleet)
    mission = view.mission
    goals = {g.id: g for g in mission.goals}
    out: dict[str, tuple[VehicleMission, bool]] = {}
    for aid, path in re.plan.paths.items():
        run = view.runs[aid]
        same = re.old_assignment.get(aid) == path.goal and is_flying_to_goal(run)
        if same and not rescheduled(re, aid):
            continue  # already flying there, on schedule: leave its mission alone
        snap = view.snapshot(run)
        assert snap is not None and snap.p_world_m is not None
        airborne = not snap.on_ground
        new = build_continuation_mission(
            path, snap.p_world_m, goals[path.goal].position_m, mission.flight,
            mission.world.geo_origin, airborne=airborne,
        )  # fmt: skip
        out[aid] = (new, airborne)
    return out


def planning_failed(reason: str, exc: GcsError) -> ev.Alert:
    """The alert when re-planning fails (the flight goes on with the old assignment)."""
    return ev.Alert(message=f"re-assignment after {reason} failed: {exc}")
