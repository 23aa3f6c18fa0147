"""The ground-station core that ``gcs fly`` and the TUI drive: connect, plan, upload, fly.

Every step is a blocking method (the TUI runs them in thread workers); progress and results
go out as events on an :class:`EventBus`. Agent i flies the vehicle with the agent's
``sysid``, or system id i + 1 (PX4 SITL instance i) when the mission gives none.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from gcs.core import events as ev
from gcs.core.items import MissionItem
from gcs.core.mission_build import VehicleMission, build_vehicle_mission
from gcs.core.monitor import VehicleRun
from gcs.errors import AssignmentError, CommandDenied, LinkError
from gcs.link import commands
from gcs.link.connection import Link, TlogFactory
from gcs.link.mission_upload import upload_mission
from gcs.mission import Mission
from gcs.plan_types import PlanResult

HEARTBEAT_TIMEOUT_S = 3.0
_PROGRESS_PERIOD_S = 0.5
_GCS_HEARTBEAT_PERIOD_S = 1.0


def expected_sysids(mission: Mission) -> dict[str, int]:
    """Agent id -> system id: the agent's own, else its index + 1."""
    return {a.id: a.sysid if a.sysid is not None else i + 1 for i, a in enumerate(mission.agents)}


def unreachable_goals(plan: PlanResult) -> tuple[str, ...]:
    """Goals no agent can reach (a column of the cost matrix that is all inf)."""
    finite = np.isfinite(np.asarray(plan.cost_matrix, dtype=np.float64))
    return tuple(g for j, g in enumerate(plan.goals) if not bool(finite[:, j].any()))


class FleetCore:
    """One mission flown by one fleet over one link."""

    def __init__(self, mission: Mission, bus: ev.EventBus | None = None) -> None:
        self.mission = mission
        self.bus = bus or ev.EventBus()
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
    ) -> dict[str, int]:
        """Open the link and wait for every agent's vehicle (LinkError names missing ids)."""
        sysid_of = expected_sysids(self.mission)
        self.link = Link(urls, self.mission.world.geo_origin, tlog_factory=tlog_factory)
        self.link.wait_for_vehicles(list(sysid_of.values()), timeout_s, poll=poll)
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

        try:
            plan = plan_mission(self.mission, full_matrix=True, allow_partial=allow_partial)
        except AssignmentError as exc:
            raise AssignmentError(f"{exc} (--allow-partial flies the rest)") from None
        self.set_plan(plan)
        return plan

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

    def missions(self) -> dict[str, VehicleMission]:
        """The mission of every assigned agent."""
        return {aid: r.mission for aid, r in self.runs.items() if r.mission is not None}

    # --- upload and go --------------------------------------------------------------------
    def upload(self, items_of: dict[str, Sequence[MissionItem]] | None = None) -> None:
        """Upload every assigned vehicle's mission, all at once (first failure raised)."""
        link = self._link()
        if items_of is None:
            items_of = {aid: m.items for aid, m in self.missions().items()}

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
        """Arm the assigned vehicles, then start all their missions together."""
        link = self._link()
        chosen = list(agents) if agents is not None else list(self.missions())
        self._for_each(chosen, lambda a: self._arm(link, a), "arm", strict=True)
        now = time.monotonic()
        for aid in chosen:
            self.runs[aid].started_wall_s = now
        self._for_each(
            chosen, lambda a: commands.start_mission(link, self.runs[a].sysid), "start", True
        )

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
            if r.lost or r.crashed or r.sysid not in link.sysids():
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
            samples = state.track_since(run.track_len)
            happened = run.update(snap, samples, acc, HEARTBEAT_TIMEOUT_S, now)
            for event in happened:
                self.bus.emit(event)
            due = now - self._last_progress.get(aid, 0.0) >= _PROGRESS_PERIOD_S
            if run.assigned and (due or happened):
                self._last_progress[aid] = now
                self.bus.emit(run.progress(snap))

    def assigned_runs(self) -> list[VehicleRun]:
        """Runs of the vehicles that fly to a goal."""
        return [r for r in self.runs.values() if r.assigned]

    def done(self) -> bool:
        """Every assigned vehicle reached its goal and landed, or dropped out."""
        return all(r.finished for r in self.assigned_runs())

    def succeeded(self) -> bool:
        """Every assigned vehicle reached its goal and landed, none crashed or was lost."""
        return all(r.goal_reached and r.landed and not r.crashed for r in self.assigned_runs())

    def wait(
        self,
        until: Callable[[], bool],
        timeout_s: float,
        *,
        on_fault: Callable[[VehicleRun], None] | None = None,
        period_s: float = 0.05,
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
            if until():
                return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(period_s)

    def fly_until_done(
        self, timeout_s: float, *, land_others_on_fault: bool = True
    ) -> tuple[bool, str]:
        """Monitor the flight until every assigned vehicle is done or the timeout.

        A vehicle that crashes or is lost is reported; unless told to go on, every other
        vehicle is then landed. Returns (success, reason).
        """

        def on_fault(run: VehicleRun) -> None:
            what = "crashed" if run.crashed else "was lost (no heartbeat)"
            self.bus.emit(ev.Alert(message=f"{run.agent.id} (system id {run.sysid}) {what}"))
            if land_others_on_fault:
                self.bus.emit(ev.Alert(message="landing every other vehicle"))
                self.land_all()

        if not self.wait(self.done, timeout_s, on_fault=on_fault):
            self.bus.emit(ev.Alert(message=f"flight timed out after {timeout_s:g} s: landing"))
            return False, f"timed out after {timeout_s:g} s"
        if self.succeeded():
            return True, "every assigned vehicle reached its goal and landed"
        faulted = [r.agent.id for r in self.assigned_runs() if r.crashed or r.lost]
        return False, f"vehicle(s) {', '.join(faulted)} crashed or were lost"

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
