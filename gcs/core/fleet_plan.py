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
from gcs.errors import AssignmentError
from gcs.mission.spec import Mission
from gcs.planning.plan_types import PlanResult
from gcs.planning.world import VoxelWorld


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

    def world(self) -> VoxelWorld:
        """The mission's voxel world (built once)."""
        if self._world is None:
            self._world = VoxelWorld.from_spec(self.mission.world)
        return self._world

    def set_plan(self, plan: PlanResult) -> None:
        """Adopt a plan: build every assigned vehicle's mission."""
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
