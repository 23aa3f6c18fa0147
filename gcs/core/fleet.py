"""The ground-station core that ``gcs fly`` and the TUI drive: connect, plan, upload, fly.

Every step is a blocking method (the TUI runs them in thread workers); progress and results
go out as events on an :class:`EventBus`. Agent i flies the vehicle with the agent's
``sysid``, or system id i + 1 (PX4 SITL instance i) when the mission gives none.
"""

from __future__ import annotations

import contextlib
import time
from collections import deque
from collections.abc import Callable, Collection, Mapping, Sequence

import numpy as np

from gcs.core import events as ev
from gcs.core import outcome as oc
from gcs.core import reassign as ra
from gcs.core.fleet_commands import VEHICLE_COMMANDS
from gcs.core.fleet_reassign import FleetReassign
from gcs.core.mission_build import VehicleMission, build_vehicle_mission
from gcs.core.monitor import VehicleRun
from gcs.core.separation_guard import SeparationGuard
from gcs.errors import AssignmentError, LinkError
from gcs.link import commands
from gcs.link.connection import Link, TlogFactory
from gcs.link.mission_upload import upload_mission
from gcs.mission.items import MissionItem
from gcs.mission.spec import Mission
from gcs.planning.plan_types import PlanResult
from gcs.planning.world import VoxelWorld
from gcs.signing.key import SigningKey

HEARTBEAT_TIMEOUT_S = 3.0
HELD_LANDING_PATIENCE_S = 30.0
"""At least this long (else what is left of the flight's timeout) for the held vehicles to
land at the end of a flight, s."""
_PROGRESS_PERIOD_S = 0.5
_GCS_HEARTBEAT_PERIOD_S = 1.0
__all__ = ["VEHICLE_COMMANDS", "FleetCore", "expected_sysids", "unreachable_goals"]


def expected_sysids(mission: Mission) -> dict[str, int]:
    """Agent id -> system id: the agent's own, else its index + 1."""
    return {a.id: a.sysid if a.sysid is not None else i + 1 for i, a in enumerate(mission.agents)}


def unreachable_goals(plan: PlanResult) -> tuple[str, ...]:
    """Goals no agent can reach (a column of the cost matrix that is all inf)."""
    finite = np.isfinite(np.asarray(plan.cost_matrix, dtype=np.float64))
    return tuple(g for j, g in enumerate(plan.goals) if not bool(finite[:, j].any()))


class FleetCore(FleetReassign):
    """One mission flown by one fleet over one link (operator commands in
    :mod:`gcs.core.fleet_commands`, the re-assignment flow in :mod:`gcs.core.fleet_reassign`,
    the live separation watch in :mod:`gcs.core.separation_guard`)."""

    def __init__(
        self,
        mission: Mission,
        bus: ev.EventBus | None = None,
        *,
        lost_after_s: float = HEARTBEAT_TIMEOUT_S,
        separation_watch: bool = True,
    ) -> None:
        """``separation_watch``: False records live separation but never warns or holds."""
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
        self._link_warnings: deque[str] = deque(maxlen=100)
        """Lines from the link's receive threads (dropped packets), emitted by poll()."""
        self.separation = SeparationGuard(self, enabled=separation_watch)
        self.poll_checks: list[Callable[[], None]] = []
        """Called first at every poll; one may raise to end the flight (a full disk)."""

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
        vehicle_addresses: Mapping[int, tuple[str, int]] | None = None,
    ) -> dict[str, int]:
        """Open the link and wait for every agent's vehicle but the optional ones (LinkError
        names missing ids); an optional vehicle that shows up later is heard as usual.

        With a signing key, everything sent and accepted is signed (MAVLink 2).
        ``vehicle_addresses`` (system id -> address its packets come from, known when the
        ground station started the simulator) pins each route before the first packet; the
        link's warnings about dropped packets become Alerts at the next poll."""
        sysid_of = expected_sysids(self.mission)
        self.link = Link(
            urls,
            self.mission.world.geo_origin,
            tlog_factory=tlog_factory,
            signing_key=signing_key,
            on_warning=self._link_warnings.append,
            vehicle_addresses=vehicle_addresses,
        )
        optional = set(optional_sysids)
        required = [s for s in sysid_of.values() if s not in optional]
        self.link.wait_for_vehicles(required, timeout_s, poll=poll)
        self.bus.emit(ev.VehiclesConnected(sysid_of=sysid_of))
        return sysid_of

    # --- planning -------------------------------------------------------------------------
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

    # --- monitoring -----------------------------------------------------------------------
    def poll(self) -> None:
        """Read every vehicle's new state once and emit what it implies."""
        for check in list(self.poll_checks):
            check()
        link = self._link()
        while self._link_warnings:
            self.bus.emit(ev.Alert(message=f"link: {self._link_warnings.popleft()}"))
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
                run.note_statustext(text)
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
        self.separation.tick(time.time())

    def assigned_runs(self) -> list[VehicleRun]:
        """Runs of the vehicles that fly to a goal."""
        return [r for r in self.runs.values() if r.assigned]

    def done(self) -> bool:
        """Every assigned vehicle reached its goal and landed, dropped out or is held."""
        return all(r.finished or r.held for r in self.assigned_runs())

    # --- re-assignment --------------------------------------------------------------------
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
    ) -> oc.FlightResult:
        """Monitor the flight until every assigned vehicle is done or the timeout.

        A vehicle that crashes or is lost is reported. With ``reassign`` the goals not yet
        reached are assigned again and the flight goes on (a vehicle heard again is held;
        freed vehicles take unserved goals); otherwise, unless told to go on, every other
        vehicle is landed. At the end, held vehicles still in the air are landed and waited
        for (``land_patience_s``; default: what is left of the timeout, at least
        HELD_LANDING_PATIENCE_S); one that does not land fails the flight. Returns the typed
        outcome (:mod:`gcs.core.outcome`), which still unpacks as (goals served, reason).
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
            return self.outcome(timed_out_s=timeout_s)
        patience_s = land_patience_s
        if patience_s is None:
            patience_s = max(HELD_LANDING_PATIENCE_S, deadline - time.monotonic())
        still_up = self.land_held(patience_s)
        return self.outcome(not_landed=still_up, landing_patience_s=patience_s)

    def outcome(
        self,
        *,
        timed_out_s: float | None = None,
        not_landed: Sequence[str] = (),
        landing_patience_s: float = 0.0,
    ) -> oc.FlightResult:
        """The flight's outcome from the records (rules in :mod:`gcs.core.outcome`)."""
        return oc.judge(
            list(self.runs.values()),
            self.reached_goals,
            [r.reason for r in self.reassignments],
            timed_out_s=timed_out_s,
            not_landed=not_landed,
            landing_patience_s=landing_patience_s,
        )

    def close(self) -> None:
        """Close the link (and the .tlog files)."""
        if self.link is not None:
            self.link.close()
