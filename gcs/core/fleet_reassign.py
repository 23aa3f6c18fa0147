"""The fleet core's live re-assignment flow: re-plan the open goals from where the vehicles
are (:mod:`gcs.core.reassign`), upload and start the new missions in flight, hold the
vehicles whose new mission failed and plan again without them, give unserved goals to freed
vehicles, and the operator's re-plan (a mixin of :class:`gcs.core.fleet.FleetCore`)."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from gcs.core import events as ev
from gcs.core import reassign as ra
from gcs.core.fleet_commands import FleetCommands
from gcs.core.mission_build import VehicleMission
from gcs.errors import GcsError
from gcs.mission.spec import Objective


class FleetReassign(FleetCommands):
    """Re-assignment in flight (its state lives in FleetCore)."""

    reassignments: list[ra.Reassignment]
    failed_replans: set[tuple[frozenset[str], frozenset[str]]]

    if TYPE_CHECKING:

        def fleet_view(self) -> ra.FleetView: ...

    def reassign(
        self, reason: str, *, include_flying: bool = True, objective: Objective | None = None
    ) -> ra.Reassignment | None:
        """Assign the goals not reached yet again, from where the vehicles are, upload the new
        missions in flight and go on (see :mod:`gcs.core.reassign`); None if nothing to do
        or planning failed (said in an Alert: the flight goes on as it was)."""
        try:
            re = ra.replan(
                self.fleet_view(), reason, include_flying=include_flying, objective=objective,
                refresh=self.fleet_view,
            )  # fmt: skip
        except GcsError as exc:
            self.bus.emit(ra.planning_failed(reason, exc))
            return None
        if re is None:
            self.bus.emit(ev.Alert(message=f"{reason}: no vehicle can take an open goal"))
            return None
        missions = ra.continuation_missions(self.fleet_view(), re)
        failed = self._fly_new_missions(re, missions)
        re = re.flown({a: a not in failed for a in missions}, failed)
        self.reassignments.append(re)
        self.bus.emit(re.event())
        for aid, why in failed.items():
            self.hold_for_good(
                aid, f"new mission ({why}) failed: holding it, re-planning without it"
            )
        dropped = [
            a
            for a in re.old_assignment
            if a not in re.new_assignment and ra.is_flying_to_goal(self.runs[a])
        ]
        if dropped:
            self.bus.emit(ev.Alert(message=f"no goal left for {', '.join(dropped)}: landing"))
            self.land_all(dropped)
        self.changed()
        if failed:  # the held vehicles are no candidates: bounded by the fleet's size
            why = f"{reason}; upload to {', '.join(failed)} failed"
            self.reassign(why, include_flying=include_flying, objective=objective)
        return re

    def _fly_new_missions(
        self, re: ra.Reassignment, missions: dict[str, tuple[VehicleMission, bool]]
    ) -> dict[str, str]:
        """Upload and start every new mission, all at once; agent -> "goal: error" of each
        that failed (that vehicle keeps its old mission in the records)."""
        goals = {g.id: g for g in self.mission.goals}
        assert re.plan is not None
        paths, link = re.plan.paths, self.require_link()
        failed: dict[str, str] = {}

        def fly(aid: str) -> None:
            mission, airborne = missions[aid]
            run = self.runs[aid]
            try:
                retries = link.upload_mission(run.sysid, mission.items)
                n = len(mission.items)
                self.bus.emit(
                    ev.MissionUploaded(agent=aid, sysid=run.sysid, items=n, retries=retries)
                )
                if airborne:  # go on from item 0 of the new mission without landing
                    link.set_mission_current(run.sysid, 0)
                    if link.snapshot(run.sysid).mode != "AUTO.MISSION":
                        link.start_mission(run.sysid)
                else:
                    self.arm_vehicle(link, aid)
                    link.start_mission(run.sysid)
            except Exception as exc:
                failed[aid] = f"{mission.goal}: {exc}"
                raise
            run.take_mission(goals[mission.goal], paths[aid], mission, time.monotonic())

        self.for_each(list(missions), fly, "reassign")
        return failed

    def operator_replan(self, objective: Objective | None = None) -> ra.Reassignment:
        """The operator's re-plan in flight: :meth:`reassign` with the reason
        ``ra.OPERATOR_REPLAN`` (and the operator's objective, if given); GcsError when no
        vehicle flies to a goal (before take-off ``plan`` is the way) or nothing was
        re-assigned (the Alert says why)."""
        if not any(ra.is_flying_to_goal(r) for r in self.runs.values()):
            raise GcsError("no vehicle is flying to a goal: nothing to re-plan in flight")
        re = self.reassign(ra.OPERATOR_REPLAN, objective=objective)
        if re is None:
            raise GcsError("nothing re-assigned (see the alert)")
        return re

    def tick_reassign(self) -> None:
        """Hold vehicles heard again after being lost; give unserved goals to freed ones."""
        for aid, run in self.runs.items():
            if run.returned and not run.held:
                self.count_goal_passed(aid, "while unheard")
                self.hold_for_good(aid, "is back: holding it, not re-using it")
        for aid, run in self.runs.items():
            goal = run.goal.id if run.goal is not None else None
            if (
                run.assigned
                and not (run.held or run.goal_reached or run.crashed or run.lost)
                and (goal in self.reached_goals)
            ):
                why = f"flies to {goal}, which another vehicle reached: holding it"
                self.hold_for_good(aid, why)  # not sent onto the vehicle standing there
        view = self.fleet_view()
        open_ = ra.unserved_goals(view)
        if not open_:
            return
        free = ra.candidates(view, include_flying=False)
        key = (frozenset(open_), frozenset(free))
        if not free or key in self.failed_replans:
            return
        if self.reassign("vehicle(s) free for unserved goal(s)", include_flying=False) is None:
            self.failed_replans.add(key)
