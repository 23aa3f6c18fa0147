"""The ground-station core that ``gcs fly`` and the TUI drive: connect, plan, upload, fly.

Every step is a blocking method (the TUI runs them in thread workers); progress and results
go out as events on an :class:`EventBus`. Agent i flies the vehicle with the agent's
``sysid``, or system id i + 1 (PX4 SITL instance i) when the mission gives none.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Collection, Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from gcs.core import events as ev
from gcs.core import reassign as ra
from gcs.core.items import MissionItem
from gcs.core.mission_build import VehicleMission, build_vehicle_mission
from gcs.core.monitor import VehicleRun
from gcs.errors import AssignmentError, CommandDenied, GcsError, LinkError
from gcs.link import commands
from gcs.link.connection import Link, TlogFactory
from gcs.link.mission_upload import upload_mission
from gcs.mission import Mission, Objective
from gcs.plan_types import PlanResult
from gcs.signing_key import SigningKey
from gcs.world import VoxelWorld

HEARTBEAT_TIMEOUT_S = 3.0
HELD_LANDING_PATIENCE_S = 30.0
"""At least this long (else what is left of the flight's timeout) for the held vehicles to
land at the end of a flight, s."""
_PROGRESS_PERIOD_S = 0.5
_GCS_HEARTBEAT_PERIOD_S = 1.0
MAV_CMD_DO_SET_MISSION_CURRENT = 224
VEHICLE_COMMANDS: dict[str, Callable[[Link, int], None]] = {
    "hold": commands.hold,
    "rtl": commands.return_to_launch,
    "land": commands.land,
}
"""The operator commands one vehicle can be sent (:meth:`FleetCore.command_vehicle`)."""


def expected_sysids(mission: Mission) -> dict[str, int]:
    """Agent id -> system id: the agent's own, else its index + 1."""
    return {a.id: a.sysid if a.sysid is not None else i + 1 for i, a in enumerate(mission.agents)}


def unreachable_goals(plan: PlanResult) -> tuple[str, ...]:
    """Goals no agent can reach (a column of the cost matrix that is all inf)."""
    finite = np.isfinite(np.asarray(plan.cost_matrix, dtype=np.float64))
    return tuple(g for j, g in enumerate(plan.goals) if not bool(finite[:, j].any()))


class FleetCore:
    """One mission flown by one fleet over one link."""

    def __init__(
        self,
        mission: Mission,
        bus: ev.EventBus | None = None,
        *,
        lost_after_s: float = HEARTBEAT_TIMEOUT_S,
    ) -> None:
        self.mission = mission
        self.bus = bus or ev.EventBus()
        self.lost_after_s = lost_after_s
        """A vehicle silent for longer than this (no heartbeat) is declared lost, s."""
        self.reached_goals: set[str] = set()
        self.reassignments: list[ra.Reassignment] = []
        self.on_change: list[Callable[[], None]] = []
        """Called after every change of assignment, missions or reached goals (checkpoint)."""
        self._world: VoxelWorld | None = None
        self._failed_replans: set[tuple[frozenset[str], frozenset[str]]] = set()
        self.link: Link | None = None
        self.plan_result: PlanResult | None = None
        sysid_of = expected_sysids(mission)
        self.runs: dict[str, VehicleRun] = {
            a.id: VehicleRun(a, sysid_of[a.id]) for a in mission.agents
        }
        self._last_progress: dict[str, float] = {}
        self._last_gcs_heartbeat = 0.0

    # --- connection -----------------------------------------------------------------------
    def connect(
        self,
        urls: Sequence[str],
        timeout_s: float,
        *,
        tlog_factory: TlogFactory | None = None,
        poll: Callable[[], None] | None = None,
        signing_key: SigningKey | None = None,
        optional_sysids: Collection[int] = (),
    ) -> dict[str, int]:
        """Open the link and wait for every agent's vehicle but the optional ones (LinkError
        names missing ids); an optional vehicle that shows up later is heard as usual.

        With a signing key, everything sent is signed (MAVLink 2)."""
        sysid_of = expected_sysids(self.mission)
        self.link = Link(
            urls, self.mission.world.geo_origin, tlog_factory=tlog_factory, signing_key=signing_key
        )
        optional = set(optional_sysids)
        required = [s for s in sysid_of.values() if s not in optional]
        self.link.wait_for_vehicles(required, timeout_s, poll=poll)
        self.bus.emit(ev.VehiclesConnected(sysid_of=sysid_of))
        return sysid_of

    def _link(self) -> Link:
        if self.link is None:
            raise LinkError("not connected")
        return self.link

    # --- planning -------------------------------------------------------------------------
    def plan(self, *, allow_partial: bool = False) -> PlanResult:
        """Costs, assignment and paths; unreachable goals fail unless allow_partial."""
        from gcs.plan import plan_mission

        pairs = len(self.mission.agents) * len(self.mission.goals)
        try:
            plan = plan_mission(
                self.mission,
                full_matrix=pairs <= ra.FULL_MATRIX_MAX_PAIRS,
                world=self.world(),
                allow_partial=allow_partial,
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

    def changed(self) -> None:
        """Tell the checkpoint hooks that assignment, missions or reached goals changed."""
        for hook in list(self.on_change):
            hook()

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

    # --- upload and go --------------------------------------------------------------------
    def upload(self, items_of: dict[str, Sequence[MissionItem]] | None = None) -> None:
        """Upload every assigned vehicle's mission, all at once (first failure raised)."""
        link = self._link()
        if items_of is None:
            items_of = {aid: m.items for aid, m in self.missions().items()}

        self._hold_landed_in_mission(list(items_of))

        def one(aid: str) -> None:
            run = self.runs[aid]
            retries = upload_mission(link, run.sysid, items_of[aid])
            self.bus.emit(
                ev.MissionUploaded(
                    agent=aid, sysid=run.sysid, items=len(items_of[aid]), retries=retries
                )
            )

        self._for_each(list(items_of), one, "upload", strict=True)

    def go(self, agents: Sequence[str] | None = None) -> None:
        """Arm the assigned vehicles, then start all their missions together.

        Vehicles on the ground still in AUTO.MISSION are put in AUTO.LOITER first (see
        :meth:`_hold_landed_in_mission`)."""
        link = self._link()
        chosen = list(agents) if agents is not None else list(self.missions())
        self._hold_landed_in_mission(chosen)
        now = time.monotonic()  # from here on a vehicle may fly: its goal is watched
        for aid in chosen:
            self.runs[aid].started_wall_s = now
        self._for_each(chosen, lambda a: self._arm(link, a), "arm", strict=True)
        self._for_each(
            chosen, lambda a: commands.start_mission(link, self.runs[a].sysid), "start", True
        )
        self.changed()  # the start times go to the checkpoint (a resume knows who flies)

    def _hold_landed_in_mission(self, agents: Sequence[str]) -> None:
        """AUTO.LOITER for the vehicles on the ground still in AUTO.MISSION (they landed at the
        end of an earlier mission). As PX4 does, such a vehicle starts a mission when it is
        armed, or at once when a new one is uploaded while it is still armed: before the
        others, and at a high --speed it may even finish before MISSION_START, which then
        flies the mission again or finds it finished. Vehicles in the air are left alone."""
        link = self._link()

        def landed_in_mission(aid: str) -> bool:
            snap = link.snapshot(self.runs[aid].sysid)
            return snap.mode == "AUTO.MISSION" and snap.on_ground

        chosen = [a for a in agents if landed_in_mission(a)]
        self._for_each(chosen, lambda a: commands.hold(link, self.runs[a].sysid), "hold", True)

    def _arm(self, link: Link, agent: str, patience_s: float = 180.0) -> None:
        """Arm, retrying while the vehicle answers TEMPORARILY_REJECTED (still starting up:
        the first start of sitl-sim builds its NMPC solver), and saying so once."""
        sysid = self.runs[agent].sysid
        deadline = time.monotonic() + patience_s
        told = False
        while True:
            try:
                commands.arm(link, sysid)
                return
            except CommandDenied as exc:
                if "TEMPORARILY_REJECTED" not in str(exc) or time.monotonic() > deadline:
                    raise
                if not told:
                    told = True
                    text = link.vehicle(sysid).last_statustext()
                    why = f" ({text})" if text else ""
                    self.bus.emit(ev.Info(message=f"{agent}: not ready to arm yet{why}, waiting"))
                time.sleep(0.2)

    def _for_each(
        self, agents: Sequence[str], fn: Callable[[str], None], action: str, strict: bool = False
    ) -> None:
        if not agents:
            return
        with ThreadPoolExecutor(max_workers=min(16, len(agents))) as pool:
            futures = {a: pool.submit(fn, a) for a in agents}
        first: BaseException | None = None
        for aid, fut in futures.items():
            exc = fut.exception()
            self.bus.emit(
                ev.CommandResult(
                    action=action,
                    agent=aid,
                    sysid=self.runs[aid].sysid,
                    ok=exc is None,
                    message=str(exc) if exc else "",
                )
            )
            if exc is not None and first is None:
                first = exc
        if first is not None and strict:
            raise first

    # --- operator actions -----------------------------------------------------------------
    def _flying(self) -> list[str]:
        """Agents whose vehicle is armed or off the ground, and still answering."""
        link = self._link()
        out = []
        for aid, r in self.runs.items():
            if (r.lost and not r.returned) or r.crashed or r.sysid not in link.sysids():
                continue
            snap = link.snapshot(r.sysid)
            if snap.armed or not snap.on_ground:
                out.append(aid)
        return out

    def hold_all(self) -> None:
        """Every vehicle in the air holds its position."""
        link = self._link()
        self._for_each(self._flying(), lambda a: commands.hold(link, self.runs[a].sysid), "hold")

    def land_all(self, agents: Sequence[str] | None = None) -> None:
        """Every vehicle (or the given ones) lands where it is."""
        link = self._link()
        chosen = self._flying() if agents is None else list(agents)
        self._for_each(chosen, lambda a: commands.land(link, self.runs[a].sysid), "land")

    def rtl_all(self) -> None:
        """Every vehicle returns to its launch position."""
        link = self._link()
        self._for_each(
            self._flying(), lambda a: commands.return_to_launch(link, self.runs[a].sysid), "rtl"
        )

    def abort(self) -> None:
        """Hold, then land: what Ctrl-C does."""
        self.hold_all()
        self.land_all()

    def command_vehicle(self, agent: str, action: str) -> None:
        """Send one operator command (hold, rtl or land) to one agent's vehicle, flying or
        not: a CommandResult event, and CommandDenied (naming the MAV_RESULT) or LinkError
        (no answer) raised."""
        if agent not in self.runs or action not in VEHICLE_COMMANDS:
            raise GcsError(f"no command {action!r} for agent {agent!r}")
        link, send = self._link(), VEHICLE_COMMANDS[action]
        self._for_each([agent], lambda a: send(link, self.runs[a].sysid), action, strict=True)

    # --- monitoring -----------------------------------------------------------------------
    def poll(self) -> None:
        """Read every vehicle's new state once and emit what it implies."""
        link = self._link()
        now = time.monotonic()
        if now - self._last_gcs_heartbeat >= _GCS_HEARTBEAT_PERIOD_S:
            self._last_gcs_heartbeat = now
            with contextlib.suppress(LinkError):
                link.send_gcs_heartbeats()
        acc = self.mission.flight.acceptance_radius_m
        heard = set(link.sysids())
        for aid, run in self.runs.items():
            if run.sysid not in heard:
                continue
            state = link.vehicle(run.sysid)
            for _t, severity, text in state.drain_statustexts():
                self.bus.emit(ev.StatusText(sysid=run.sysid, severity=severity, text=text))
            snap = state.snapshot()
            samples, run.track_len = state.track_from(run.track_len)
            was_airborne = run.airborne
            happened = run.update(snap, samples, acc, self.lost_after_s, now)
            for event in happened:
                self.bus.emit(event)
            if any(isinstance(e, ev.GoalReached) for e in happened) and run.goal is not None:
                self.reached_goals.add(run.goal.id)
            if happened or run.airborne != was_airborne:
                self.changed()
            due = now - self._last_progress.get(aid, 0.0) >= _PROGRESS_PERIOD_S
            if run.assigned and (due or happened):
                self._last_progress[aid] = now
                self.bus.emit(run.progress(snap))

    def assigned_runs(self) -> list[VehicleRun]:
        """Runs of the vehicles that fly to a goal."""
        return [r for r in self.runs.values() if r.assigned]

    def done(self) -> bool:
        """Every assigned vehicle reached its goal and landed, dropped out or is held."""
        return all(r.finished or r.held for r in self.assigned_runs())

    def succeeded(self) -> bool:
        """Every assigned vehicle reached its goal and landed, none crashed or was lost;
        after a re-assignment: every goal ever assigned was reached (by some vehicle) and
        every vehicle still in contact landed."""
        runs = self.assigned_runs()
        if not self.reassignments:
            return all(r.goal_reached and r.landed and not r.crashed for r in runs)
        served = {
            g for r in runs for g in [r.goal.id if r.goal else ""] + [h[0] for h in r.history]
        }
        served.discard("")
        active_landed = all(r.landed for r in runs if not (r.lost or r.crashed))
        return served <= self.reached_goals and active_landed

    # --- re-assignment --------------------------------------------------------------------
    def reassign(
        self, reason: str, *, include_flying: bool = True, objective: Objective | None = None
    ) -> ra.Reassignment | None:
        """Assign the goals not reached yet again, from where the vehicles are, upload the new
        missions in flight and go on (see :mod:`gcs.core.reassign`); None if nothing to do
        or planning failed (said in an Alert: the flight goes on as it was)."""
        try:
            re = ra.replan(self, reason, include_flying=include_flying, objective=objective)
        except GcsError as exc:
            self.bus.emit(ra.planning_failed(reason, exc))
            return None
        if re is None:
            self.bus.emit(ev.Alert(message=f"{reason}: no vehicle can take an open goal"))
            return None
        missions = ra.continuation_missions(self, re)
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

    def _hold(self, aid: str, why: str) -> None:
        """Hold one vehicle (in the air: AUTO.LOITER) and never re-use it; a refused or
        unanswered hold is an Alert naming the vehicle and the result, nothing more."""
        run, link = self.runs[aid], self._link()
        run.held = True
        self.bus.emit(ev.Alert(message=f"{aid} (system id {run.sysid}) {why}"))
        try:
            if not link.snapshot(run.sysid).on_ground:
                commands.hold(link, run.sysid)
        except GcsError as exc:
            self.bus.emit(ev.CommandResult(
                action="hold", agent=aid, sysid=run.sysid, ok=False, message=str(exc)))  # fmt: skip
            self.bus.emit(ev.Alert(message=f"{aid} (system id {run.sysid}) not held: {exc}"))
        self.changed()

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

    def start_over(self) -> None:
        """Fresh flight watches for another flight of the same fleet (the TUI uploads a new
        plan after landing): goals reached are forgotten; track read positions, crashes and
        the record of re-assignments are kept."""
        for aid, run in list(self.runs.items()):
            fresh = VehicleRun(run.agent, run.sysid)
            fresh.track_len, fresh.crashed = run.track_len, run.crashed
            self.runs[aid] = fresh
        self.reached_goals.clear()
        self._failed_replans.clear()

    def _tick_reassign(self) -> None:
        """Hold vehicles heard again after being lost; give unserved goals to freed ones."""
        for aid, run in self.runs.items():
            if run.returned and not run.held:
                self._hold(aid, "is back: holding it, not re-using it")
        open_ = ra.unserved_goals(self)
        if not open_:
            return
        free = ra.candidates(self, include_flying=False)
        key = (frozenset(open_), frozenset(free))
        if not free or key in self._failed_replans:
            return
        if self.reassign("vehicle(s) free for unserved goal(s)", include_flying=False) is None:
            self._failed_replans.add(key)

    def wait(
        self,
        until: Callable[[], bool],
        timeout_s: float,
        *,
        on_fault: Callable[[VehicleRun], None] | None = None,
        period_s: float = 0.05,
        on_tick: Callable[[], None] | None = None,
    ) -> bool:
        """Poll until ``until()`` or timeout; True if the condition came true."""
        deadline = time.monotonic() + timeout_s
        faulted = {a for a, r in self.runs.items() if r.crashed or r.lost}
        while True:
            self.poll()
            for aid, run in self.runs.items():
                if (run.crashed or run.lost) and aid not in faulted:
                    faulted.add(aid)
                    if on_fault is not None:
                        on_fault(run)
            if on_tick is not None:
                on_tick()
            if until():
                return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(period_s)

    def fly_until_done(
        self,
        timeout_s: float,
        *,
        land_others_on_fault: bool = True,
        reassign: bool = False,
        land_patience_s: float | None = None,
    ) -> tuple[bool, str]:
        """Monitor the flight until every assigned vehicle is done or the timeout.

        A vehicle that crashes or is lost is reported. With ``reassign`` the goals not yet
        reached are assigned again and the flight goes on (a vehicle heard again is held;
        freed vehicles take unserved goals); otherwise, unless told to go on, every other
        vehicle is landed. At the end, held vehicles still in the air are landed and waited
        for (``land_patience_s``; default: what is left of the timeout, at least
        HELD_LANDING_PATIENCE_S); one that does not land fails the flight. Returns (success,
        reason).
        """

        def on_fault(run: VehicleRun) -> None:
            what = "crashed" if run.crashed else "was lost (no heartbeat)"
            self.bus.emit(ev.Alert(message=f"{run.agent.id} (system id {run.sysid}) {what}"))
            if reassign:
                self.reassign(f"{run.agent.id} {what}")
            elif land_others_on_fault:
                self.bus.emit(ev.Alert(message="landing every other vehicle"))
                self.land_all()

        tick = self._tick_reassign if reassign else None
        deadline = time.monotonic() + timeout_s
        if not self.wait(self.done, timeout_s, on_fault=on_fault, on_tick=tick):
            self.bus.emit(ev.Alert(message=f"flight timed out after {timeout_s:g} s: landing"))
            return False, f"timed out after {timeout_s:g} s"
        patience_s = land_patience_s
        if patience_s is None:
            patience_s = max(HELD_LANDING_PATIENCE_S, deadline - time.monotonic())
        still_up = self.land_held(patience_s)
        success, reason = self._outcome()
        if still_up:
            names, wait_s = ", ".join(still_up), round(patience_s)
            return False, f"{reason}; held vehicle(s) {names} did not land within {wait_s} s"
        return success, reason

    def _outcome(self) -> tuple[bool, str]:
        if self.succeeded():
            if self.reassignments:
                why = "; ".join(r.reason for r in self.reassignments)
                return True, f"every goal reached after re-assignment ({why})"
            return True, "every assigned vehicle reached its goal and landed"
        faulted = [r.agent.id for r in self.assigned_runs() if r.crashed or r.lost]
        if not faulted:
            return False, "not every goal was reached"
        return False, f"vehicle(s) {', '.join(faulted)} crashed or were lost"

    def land_held(self, patience_s: float) -> list[str]:
        """Land the held vehicles still in the air (said in an Alert) and wait for them;
        returns the ones not on the ground within ``patience_s``."""
        link = self._link()
        heard = set(link.sysids())
        up = [
            a
            for a, r in self.runs.items()
            if r.held and not r.crashed and r.sysid in heard
            and not link.snapshot(r.sysid).on_ground
        ]  # fmt: skip
        if not up:
            return []
        self.bus.emit(ev.Alert(message=f"the flight is over: landing held {', '.join(up)}"))
        self.land_all(up)

        def airborne() -> list[str]:
            return [a for a in up if not link.snapshot(self.runs[a].sysid).on_ground]

        self.wait(lambda: not airborne(), patience_s)
        return airborne()

    def all_landed(self) -> bool:
        """Every vehicle that was armed is on the ground again (or out of contact)."""
        link = self._link()
        heard = set(link.sysids())
        return all(
            r.lost or r.crashed or r.sysid not in heard or link.snapshot(r.sysid).on_ground
            for r in self.runs.values()
        )

    def close(self) -> None:
        """Close the link (and the .tlog files)."""
        if self.link is not None:
            self.link.close()
