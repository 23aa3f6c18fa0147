"""The fleet core's plan (a mixin of :class:`gcs.core.fleet.FleetCore`): the voxel world,
the mission's plan and every assigned vehicle's mission built from it, and the system id
each agent's vehicle flies with."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from gcs.core import events as ev
from gcs.core import reassign as ra
from gcs.core.mission_build import VehicleMission, build_vehicle_mission
from gcs.core.monitor import VehicleRun
from gcs.core.route_missions import plan_flown_routes, route_mission
from gcs.core.route_service import RouteService, Stop
from gcs.errors import AssignmentError
from gcs.mission.spec import Mission
from gcs.planning.plan_types import PlanResult
from gcs.planning.world import VoxelWorld
from gcs.routing.mission_plan import RoutePlan
from gcs.routing.route_deconflict import RouteDeconfliction


def expected_sysids(mission: Mission) -> dict[str, int]:
    """Agent id -> system id: the agent's own, else its index + 1."""
    return {a.id: a.sysid if a.sysid is not None else i + 1 for i, a in enumerate(mission.agents)}


def unreachable_goals(plan: PlanResult) -> tuple[str, ...]:
    """Goals no agent can reach (a column of the cost matrix that is all inf)."""
    finite = np.isfinite(np.asarray(plan.cost_matrix, dtype=np.float64))
    return tuple(g for j, g in enumerate(plan.goals) if not bool(finite[:, j].any()))


class FleetPlanning:
    """Planning of the fleet core (its runs and bus live in FleetCore)."""

    mission: Mission
    bus: ev.EventBus
    runs: dict[str, VehicleRun]
    on_change: list[Callable[[], None]]
    plan_result: PlanResult | None = None
    """The plan adopted last (:meth:`set_plan`)."""
    route_plan: RoutePlan | None = None
    """A routes mission's plan (:meth:`plan_routes`; ``plan_result`` stays None)."""
    route_schedule: RouteDeconfliction | None = None
    """The routes as flown: start delays and predicted separation."""
    route_service: RouteService | None = None
    """Which goals of the routes were served (None: a one-to-one mission)."""
    routes_end_s: float = 0.0
    """When the routes' last vehicle comes to rest, predicted, s after go."""
    _world: VoxelWorld | None = None

    if TYPE_CHECKING:

        def changed(self) -> None: ...

    def plan(self, *, allow_partial: bool = False, deconflict: bool = True) -> PlanResult:
        """Costs, assignment, paths and their schedule (``deconflict=False``: predicted and
        checked only); unreachable goals fail unless allow_partial."""
        from gcs.planning.plan import plan_mission

        pairs = len(self.mission.agents) * len(self.mission.goals)
        try:
            plan = plan_mission(
                self.mission,
                full_matrix=pairs <= ra.FULL_MATRIX_MAX_PAIRS,
                world=self.world(),
                allow_partial=allow_partial,
                deconflict=deconflict,
            )
        except AssignmentError as exc:
            raise AssignmentError(f"{exc} (--allow-partial flies the rest)") from None
        self.set_plan(plan)
        return plan

    def plan_routes(
        self,
        *,
        allow_partial: bool = False,
        deconflict: bool = True,
        progress: Callable[[float], None] | None = None,
    ) -> RoutePlan:
        """A routes mission: routes, their legs and start delays; goals no route serves
        fail unless allow_partial."""
        planned = plan_flown_routes(self.mission, self.world(), progress, deconflict=deconflict)
        plan, left = planned.plan, planned.plan.solution.unserved
        if left and not allow_partial:
            why = "; ".join(f"{plan.goals[u.goal]}: {u.reason}" for u in left[:4])
            raise AssignmentError(
                f"no route serves {len(left)} goal(s) ({why}) (--allow-partial flies the rest)"
            )
        self.set_routes(plan, planned.schedule)
        return plan

    def set_routes(self, plan: RoutePlan, schedule: RouteDeconfliction) -> None:
        """Adopt a route plan: every vehicle with a route flies it as one mission."""
        self.route_plan, self.route_schedule = plan, schedule
        self.routes_end_s = schedule.predicted_end_s
        stops: dict[str, tuple[Stop, ...]] = {}
        for aid, run in self.runs.items():
            run.path, run.goal, run.mission = None, None, None
            rl = schedule.routes.get(aid)
            if rl is not None:
                rm = route_mission(rl, self.mission)
                run.goal, run.mission, stops[aid] = rm.end, rm.mission, rm.stops
        # every vehicle is watched from the go, a spare without a route too: its times then
        # count from the go should a re-routing give it goals
        self.route_service = RouteService({aid: stops.get(aid, ()) for aid in self.runs})
        self.bus.emit(
            ev.RoutesReady(
                routes={a: tuple(s.goal for s in st) for a, st in stops.items()},
                makespan_s=schedule.predicted_end_s,
                unserved_goals=tuple(plan.goals[u.goal] for u in plan.solution.unserved),
            )
        )
        self.changed()

    def clear_routes(self) -> None:
        """Forget a routes plan (a one-to-one plan or another mission follows it)."""
        self.route_plan = self.route_schedule = self.route_service = None
        self.routes_end_s = 0.0

    def world(self) -> VoxelWorld:
        """The mission's voxel world (built once)."""
        if self._world is None:
            self._world = VoxelWorld.from_spec(self.mission.world)
        return self._world

    def set_plan(self, plan: PlanResult) -> None:
        """Adopt a plan: build every assigned vehicle's mission."""
        self.clear_routes()
        self.plan_result = plan
        goals = {g.id: g for g in self.mission.goals}
        for run in self.runs.values():
            path = plan.paths.get(run.agent.id)
            run.path, run.goal, run.mission = path, None, None
            if path is not None:
                run.goal = goals[path.goal]
                run.mission = build_vehicle_mission(
                    path,
                    run.agent.start_m,
                    run.goal.position_m,
                    self.mission.flight,
                    self.mission.world.geo_origin,
                )
        a = plan.assignment
        self.bus.emit(
            ev.PlanReady(
                assignment={r.agent.id: r.goal.id for r in self.runs.values() if r.goal},
                total_cost=float(a.total_cost),
                unserved_goals=tuple(plan.goals[j] for j in a.unserved_goals),
                unassigned_agents=tuple(plan.agents[i] for i in a.unassigned_agents),
                unreachable_goals=unreachable_goals(plan),
            )
        )
        self.changed()

    def missions(self) -> dict[str, VehicleMission]:
        """The mission of every assigned agent."""
        return {aid: r.mission for aid, r in self.runs.items() if r.mission is not None}
