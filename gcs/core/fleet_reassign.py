"""The fleet core's live re-assignment flow: re-plan the open goals from where the vehicles
are (:mod:`gcs.core.reassign`), upload and start the new missions in flight, hold the
vehicles whose new mission failed and plan again without them, give unserved goals to freed
vehicles, and the operator's re-plan (a mixin of :class:`gcs.core.fleet.FleetCore`)."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, cast

from gcs.core import events as ev
from gcs.core import reassign as ra
from gcs.core.fleet_commands import FleetCommands
from gcs.core.mission_build import VehicleMission
from gcs.errors import GcsError
from gcs.link import commands
from gcs.link.mission_upload import upload_mission
from gcs.mission.spec import Objective

if TYPE_CHECKING:
    from gcs.core.fleet import FleetCore

MAV_CMD_DO_SET_MISSION_CURRENT = 224


class FleetReassign(FleetCommands):
    """Re-assignment in flight (its state lives in FleetCore)."""

    reassignments: list[ra.Reassignment]
    _failed_replans: set[tuple[frozenset[str], frozenset[str]]]

    def _core(self) -> FleetCore:
        """This object as the FleetCore it is part of (what gcs.core.reassign reads)."""
        return cast("FleetCore", self)

    def reassign(
        self, reason: str, *, include_flying: bool = True, objective: Objective | None = None
    ) -> ra.Reassignment | None:
        """Assign the goals not reached yet again, from where the vehicles are, upload the new
        missions in flight and go on (see :mod:`gcs.core.reassign`); None if nothing to do
        or planning failed (said in an Alert: the flight goes on as it was)."""
        try:
            re = ra.replan(self._core(), reason, include_flying=include_flying, objective=objective)
        except GcsError as exc:
            self.bus.emit(ra.planning_failed(reason, exc))
            return None
        if re is None:
            self.bus.emit(ev.Alert(message=f"{reason}: no vehicle can take an open goal"))
            return None
        missions = ra.continuation_missions(self._core(), re)
        failed = self._fly_new_missions(re, missions)
        re = re.flown({a: a not in failed for a in missions}, failed)
        self.reassignments.append(re)
        self.bus.emit(re.event())
        for aid, why in failed.items():
            self._hold(aid, f"new mission ({why}) failed: holding it, re-planning without it")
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
        paths, link = re.plan.paths, self._link()
        failed: dict[str, str] = {}

        def fly(aid: str) -> None:
            mission, airborne = missions[aid]
            run = self.runs[aid]
            try:
                retries = upload_mission(link, run.sysid, mission.items)
                n = len(mission.items)
                self.bus.emit(
                    ev.MissionUploaded(agent=aid, sysid=run.sysid, items=n, retries=retries)
                )
                if airborne:  # go on from item 0 of the new mission without landing
                    commands.send_command(link, run.sysid, MAV_CMD_DO_SET_MISSION_CURRENT, (0.0,))
                    if link.snapshot(run.sysid).mode != "AUTO.MISSION":
                        commands.start_mission(link, run.sysid)
                else:
                    self._arm(link, aid)
                    commands.start_mission(link, run.sysid)
            except Exception as exc:
                failed[aid] = f"{mission.goal}: {exc}"
                raise
            run.take_mission(goals[mission.goal], paths[aid], mission, time.monotonic())

        self._for_each(list(missions), fly, "reassign")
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

    def _tick_reassign(self) -> None:
        """Hold vehicles heard again after being lost; give unserved goals to freed ones."""
        for aid, run in self.runs.items():
            if run.returned and not run.held:
                self._hold(aid, "is back: holding it, not re-using it")
        open_ = ra.unserved_goals(self._core())
        if not open_:
            return
        free = ra.candidates(self._core(), include_flying=False)
        key = (frozenset(open_), frozenset(free))
        if not free or key in self._failed_replans:
            return
        if self.reassign("vehicle(s) free for unserved goal(s)", include_flying=False) is None:
            self._failed_replans.add(key)
