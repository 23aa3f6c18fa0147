"""The ground-station core that ``gcs fly`` and the TUI drive: connect, plan, upload, fly.

Every step is a blocking method (the TUI runs them in thread workers); progress and results
go out as events on an :class:`EventBus`. Agent i flies the vehicle with the agent's
``sysid``, or system id i + 1 (PX4 SITL instance i) when the mission gives none.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Collection, Mapping, Sequence

from gcs.core import events as ev
from gcs.core import outcome as oc
from gcs.core import reassign as ra
from gcs.core.fleet_plan import FleetPlanning, expected_sysids, unreachable_goals
from gcs.core.fleet_reassign import FleetReassign
from gcs.core.fleet_reroute import FleetReroute
from gcs.core.link_port import VEHICLE_COMMANDS, LinkPort
from gcs.core.monitor import VehicleRun
from gcs.core.separation_guard import SeparationGuard
from gcs.core.supervisor import HELD_LANDING_PATIENCE_S, Supervisor
from gcs.link.connection import TlogFactory
from gcs.link.fleet_link import FleetLink
from gcs.mission.items import MissionItem
from gcs.mission.spec import Mission
from gcs.signing.key import SigningKey

HEARTBEAT_TIMEOUT_S = 3.0
__all__ = [
    "HELD_LANDING_PATIENCE_S", "VEHICLE_COMMANDS", "FleetCore", "expected_sysids",
    "unreachable_goals",
]  # fmt: skip


class FleetCore(FleetPlanning, FleetReassign, FleetReroute):
    """One mission flown by one fleet over one link port (operator commands in
    :mod:`gcs.core.fleet_commands`, the re-assignment flow in :mod:`gcs.core.fleet_reassign`,
    the poll loop in :mod:`gcs.core.supervisor`, the live separation watch in
    :mod:`gcs.core.separation_guard`)."""

    def __init__(
        self,
        mission: Mission,
        bus: ev.EventBus | None = None,
        *,
        lost_after_s: float = HEARTBEAT_TIMEOUT_S,
        separation_watch: bool = True,
        link: LinkPort | None = None,
    ) -> None:
        """``separation_watch``: False records live separation but never warns or holds;
        ``link``: a link to use at once (else :meth:`attach` or :meth:`connect` one)."""
        self.mission = mission
        self.bus = bus or ev.EventBus()
        self.lost_after_s = lost_after_s
        """A vehicle silent for longer than this (no heartbeat) is declared lost, s."""
        self.reached_goals: set[str] = set()
        self.left_hovering: set[str] = set()
        """Held at goals a lost vehicle may stand at: not landed there, safe hovering."""
        self.reassignments: list[ra.Reassignment] = []
        self.reroutes: list[str] = []
        self.on_change: list[Callable[[], None]] = []
        """Called after every change of assignment, missions or reached goals (checkpoint)."""
        self.failed_replans: set[tuple[frozenset[str], frozenset[str]]] = set()
        """(open goals, free vehicles) whose re-plan found nothing: not tried again."""
        self.link: LinkPort | None = link
        sysid_of = expected_sysids(mission)
        self.runs: dict[str, VehicleRun] = {
            a.id: VehicleRun(a, sysid_of[a.id]) for a in mission.agents
        }
        self.supervisor = Supervisor(self)
        self.separation = SeparationGuard(
            self, enabled=separation_watch, yields=not mission.sim.avoidance
        )
        self.poll_checks: list[Callable[[], None]] = []
        """Called first at every poll; one may raise to end the flight (a full disk)."""

    # --- connection -----------------------------------------------------------------------
    def attach(
        self,
        link: LinkPort,
        timeout_s: float,
        *,
        poll: Callable[[], None] | None = None,
        optional_sysids: Collection[int] = (),
    ) -> dict[str, int]:
        """Fly over this link: wait for every agent's vehicle but the optional ones
        (LinkError names missing ids); an optional vehicle that shows up later is heard."""
        self.link = link
        sysid_of = expected_sysids(self.mission)
        optional = set(optional_sysids)
        required = [s for s in sysid_of.values() if s not in optional]
        link.wait_for_vehicles(required, timeout_s, poll=poll)
        self.bus.emit(ev.VehiclesConnected(sysid_of=sysid_of))
        return sysid_of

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
        """Open a MAVLink link (:class:`gcs.link.fleet_link.FleetLink`, options as its) and
        :meth:`attach` it; the link's warnings become Alerts at the next poll."""
        link = FleetLink(
            urls, self.mission.world.geo_origin, tlog_factory=tlog_factory,
            signing_key=signing_key, on_warning=self.link_warning,
            vehicle_addresses=vehicle_addresses,
        )  # fmt: skip
        return self.attach(link, timeout_s, poll=poll, optional_sysids=optional_sysids)

    def link_warning(self, line: str) -> None:
        """A line from the link's receive threads (dropped packets): an Alert at next poll."""
        self.supervisor.warnings.append(line)

    def fleet_view(self) -> ra.FleetView:
        """The flight as it is now, as re-assignment reads it (no link: no vehicle heard)."""
        link = self.link
        snaps = {} if link is None else {s: link.snapshot(s) for s in link.sysids()}
        return ra.FleetView(
            self.mission, self.world(), self.runs, snaps, frozenset(self.reached_goals)
        )

    def changed(self) -> None:
        """Tell the checkpoint hooks that assignment, missions or reached goals changed."""
        for hook in list(self.on_change):
            hook()

    # --- upload and go --------------------------------------------------------------------
    def upload(
        self, items_of: dict[str, Sequence[MissionItem]] | None = None, *, strict: bool = True
    ) -> list[str]:
        """Upload every assigned vehicle's mission (or ``items_of``), all at once: the first
        failure raised (``strict``), else the agents whose upload failed."""
        link, failed = self.require_link(), []
        if items_of is None:
            items_of = {aid: m.items for aid, m in self.missions().items()}

        self.hold_landed_in_mission(list(items_of))

        def one(aid: str) -> None:
            run = self.runs[aid]
            try:
                retries = link.upload_mission(run.sysid, items_of[aid])
            except Exception:
                failed.append(aid)
                raise
            n = len(items_of[aid])
            self.bus.emit(ev.MissionUploaded(agent=aid, sysid=run.sysid, items=n, retries=retries))

        self.for_each(list(items_of), one, "upload", strict=strict)
        return sorted(failed)

    def go(self, agents: Sequence[str] | None = None) -> None:
        """Arm the assigned vehicles, then start all their missions together.

        Vehicles on the ground still in AUTO.MISSION are put in AUTO.LOITER first (see
        :meth:`hold_landed_in_mission`)."""
        link = self.require_link()
        chosen = list(agents) if agents is not None else list(self.missions())
        self.hold_landed_in_mission(chosen)
        now = time.monotonic()  # from here on a vehicle may fly: its goal is watched
        for aid in chosen:
            self.runs[aid].started_wall_s = now
        self.for_each(chosen, lambda a: self.arm_vehicle(link, a), "arm", strict=True)
        self.for_each(chosen, self.start_vehicle_mission, "start", strict=True)
        self.changed()  # the start times go to the checkpoint (a resume knows who flies)

    # --- monitoring (the poll loop is the supervisor's) -------------------------------------
    def poll(self) -> None:
        """Read every vehicle's new state once and emit what it implies."""
        self.supervisor.poll()

    @property
    def go_wall_s(self) -> float | None:
        """When the flight's first vehicle was started (monotonic s; None before the go)."""
        return min((r.started_wall_s for r in self.runs.values() if r.started_wall_s), default=None)

    def assigned_runs(self) -> list[VehicleRun]:
        """Runs of the vehicles that fly to a goal."""
        return [r for r in self.runs.values() if r.assigned]

    def done(self) -> bool:
        """Every assigned vehicle reached its goal and landed (with ``at_goal = "hover"``:
        reached its goal), dropped out or is held."""
        hover = self.mission.flight.at_goal == "hover"
        return all(
            r.finished or r.held or (hover and r.goal_reached and self._route_served(r.agent.id))
            for r in self.assigned_runs()
        )

    def _route_served(self, agent: str) -> bool:
        """Every stop of the agent's route was served (True without routes)."""
        routes = self.route_service
        return routes is None or all(g in routes.served for g in routes.route(agent))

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
        self.left_hovering.clear()
        self.failed_replans.clear()

    def wait(
        self,
        until: Callable[[], bool],
        timeout_s: float,
        *,
        on_fault: Callable[[VehicleRun], None] | None = None,
        period_s: float | None = None,
        on_tick: Callable[[], None] | None = None,
    ) -> bool:
        """Poll until ``until()`` or timeout (:meth:`Supervisor.wait`)."""
        return self.supervisor.wait(
            until, timeout_s, on_fault=on_fault, period_s=period_s, on_tick=on_tick
        )

    def fly_until_done(
        self,
        timeout_s: float,
        *,
        land_others_on_fault: bool = True,
        reassign: bool = False,
        land_patience_s: float | None = None,
        on_loss: Callable[[VehicleRun, str], None] | None = None,
    ) -> oc.FlightResult:
        """Monitor the flight until done or the timeout; the typed result
        (:meth:`Supervisor.fly_until_done`)."""
        return self.supervisor.fly_until_done(
            timeout_s, land_others_on_fault=land_others_on_fault, reassign=reassign,
            land_patience_s=land_patience_s, on_loss=on_loss,
        )  # fmt: skip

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
            [r.reason for r in self.reassignments] + self.reroutes,
            timed_out_s=timed_out_s,
            not_landed=not_landed,
            landing_patience_s=landing_patience_s,
            hovering=self.hovering_at_goals(),
            unserved=self.route_service.unserved() if self.route_service is not None else None,
        )

    def hovering_at_goals(self) -> list[str]:
        """The assigned vehicles still in the air at their goals: with ``at_goal = "hover"``
        any, else those left hovering where a lost vehicle may stand under them."""
        if self.link is None:
            return []
        hover = self.mission.flight.at_goal == "hover"
        return [
            a for a, r in self.runs.items()
            if r.assigned and r.goal_reached and not (r.landed or r.crashed or r.lost)
            and (hover or a in self.left_hovering)
            and not self.link.snapshot(r.sysid).on_ground
        ]  # fmt: skip

    def close(self) -> None:
        """Close the link (and the .tlog files)."""
        if self.link is not None:
            self.link.close()
