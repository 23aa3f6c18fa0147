"""The fleet core's commands to its vehicles: the operator's actions to the fleet or to one
vehicle, holding a vehicle for good, landing the held ones at the end, and the helpers that
send one command to many vehicles at once (a mixin of :class:`gcs.core.fleet.FleetCore`)."""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING

from gcs.core import events as ev
from gcs.core.link_port import VEHICLE_COMMANDS, LinkPort
from gcs.core.monitor import VehicleRun
from gcs.core.safe_landing import Vec3, landing_blocker, split_landings
from gcs.errors import MAV_RESULT_TEMPORARILY_REJECTED, CommandDenied, GcsError, LinkError
from gcs.mission.items import MAV_CMD_NAV_DELAY, MAV_CMD_NAV_LAND
from gcs.mission.spec import Mission

PREFLIGHT_DISARM_S = 10.0
"""PX4's COM_DISARM_PRFLT default: an armed vehicle that has not taken off after this long
disarms. A start delay waited on the pad (NAV_DELAY) counts against it, so a vehicle whose
delay is longer gets COM_DISARM_PRFLT = delay + this before it is armed."""

if TYPE_CHECKING:
    from gcs.core.route_service import RouteService
    from gcs.core.separation_guard import SeparationGuard
    from gcs.planning.world import VoxelWorld


class FleetCommands:
    """Commands of the fleet core (its state lives in FleetCore)."""

    mission: Mission
    bus: ev.EventBus
    runs: dict[str, VehicleRun]
    reached_goals: set[str]
    left_hovering: set[str]
    link: LinkPort | None
    separation: SeparationGuard
    route_service: RouteService | None

    if TYPE_CHECKING:

        def changed(self) -> None: ...

        def wait(self, until: Callable[[], bool], timeout_s: float) -> bool: ...

        def world(self) -> VoxelWorld: ...

    def require_link(self) -> LinkPort:
        """The link in use (LinkError when there is none yet)."""
        if self.link is None:
            raise LinkError("not connected")
        return self.link

    def hold_landed_in_mission(self, agents: Sequence[str]) -> None:
        """AUTO.LOITER for the vehicles on the ground still in AUTO.MISSION (they landed at the
        end of an earlier mission). As PX4 does, such a vehicle starts a mission when it is
        armed, or at once when a new one is uploaded while it is still armed: before the
        others, and at a high --speed it may even finish before MISSION_START, which then
        flies the mission again or finds it finished. Vehicles in the air are left alone."""
        link = self.require_link()

        def landed_in_mission(aid: str) -> bool:
            snap = link.snapshot(self.runs[aid].sysid)
            return snap.mode == "AUTO.MISSION" and snap.on_ground

        chosen = [a for a in agents if landed_in_mission(a)]
        self.for_each(chosen, lambda a: link.hold(self.runs[a].sysid), "hold", True)

    def start_vehicle_mission(self, aid: str) -> None:
        """MISSION_START one vehicle; a route's clock starts at the vehicle's time then (its
        newest position before the ACK), not at its next sample: a vehicle waiting on its
        pad sends few."""
        link, sysid = self.require_link(), self.runs[aid].sysid
        link.start_mission(sysid)
        if self.route_service is not None:
            self.route_service.start_clock(aid, link.snapshot(sysid).t_boot_s)

    def arm_vehicle(self, link: LinkPort, agent: str, patience_s: float = 180.0) -> None:
        """Arm, retrying while the vehicle answers TEMPORARILY_REJECTED (still starting up:
        the first start of sitl-sim builds its NMPC solver), and saying so once."""
        sysid = self.runs[agent].sysid
        snap = link.snapshot(sysid)
        if snap.armed and snap.landed_state == "ON_GROUND":
            # still armed from an earlier flight: its auto-disarm timer runs from that landing
            # (COM_DISARM_LAND) and would disarm it during this flight's pad delay; armed
            # afresh, the pre-flight timer (COM_DISARM_PRFLT, set below) starts now. A vehicle
            # that refuses (it has just lifted off: the snapshot was older) is armed already.
            with contextlib.suppress(CommandDenied):
                link.disarm(sysid)
        delay_s = self.pad_delay_s(agent)
        if delay_s > 0.5 * PREFLIGHT_DISARM_S:
            link.set_param(sysid, "COM_DISARM_PRFLT", delay_s + PREFLIGHT_DISARM_S)
        deadline = time.monotonic() + patience_s
        told = False
        while True:
            try:
                link.arm(sysid)
                return
            except CommandDenied as exc:
                rejected = exc.result == MAV_RESULT_TEMPORARILY_REJECTED
                if not rejected or time.monotonic() > deadline:
                    raise
                if not told:
                    told = True
                    text = link.last_statustext(sysid)
                    why = f" ({text})" if text else ""
                    self.bus.emit(ev.Info(message=f"{agent}: not ready to arm yet{why}, waiting"))
                time.sleep(0.2)

    def pad_delay_s(self, agent: str) -> float:
        """The start delay the vehicle's mission waits on its pad (its first NAV_DELAY)."""
        mission = self.runs[agent].mission
        if mission is None or not mission.items:
            return 0.0
        first = mission.items[0]
        return float(first.params[0]) if first.command == MAV_CMD_NAV_DELAY else 0.0

    def for_each(
        self, agents: Sequence[str], fn: Callable[[str], None], action: str, strict: bool = False
    ) -> None:
        """``fn`` for every agent at once (threads), a CommandResult each; ``strict``: the
        first failure is raised once all are done."""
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
    def flying(self) -> list[str]:
        """Agents whose vehicle is armed or off the ground, and still answering."""
        link = self.require_link()
        out = []
        for aid, r in self.runs.items():
            if (r.lost and not r.returned) or r.crashed or r.sysid not in link.sysids():
                continue
            snap = link.snapshot(r.sysid)
            if snap.armed or not snap.on_ground:
                out.append(aid)
        return out

    def taken_over(self, agents: Sequence[str]) -> list[str]:
        """The operator (or the core's fault policy) commands these vehicles now: the
        separation watch no longer releases them."""
        for aid in agents:
            self.separation.watch.forget(aid)
        return list(agents)

    def hold_all(self) -> None:
        """Every vehicle in the air holds its position."""
        link, chosen = self.require_link(), self.taken_over(self.flying())
        self.for_each(chosen, lambda a: link.hold(self.runs[a].sysid), "hold")

    def land_all(self, agents: Sequence[str] | None = None) -> None:
        """Every vehicle (or the given ones) lands where it is."""
        link = self.require_link()
        chosen = self.taken_over(self.flying() if agents is None else list(agents))
        self.for_each(chosen, lambda a: link.land(self.runs[a].sysid), "land")

    def rtl_all(self) -> None:
        """Every vehicle returns to its launch position."""
        link, chosen = self.require_link(), self.taken_over(self.flying())
        self.for_each(chosen, lambda a: link.return_to_launch(self.runs[a].sysid), "rtl")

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
        link, send = self.require_link(), VEHICLE_COMMANDS[action]
        self.for_each(
            self.taken_over([agent]), lambda a: send(link, self.runs[a].sysid), action, True
        )

    def count_goal_passed(self, aid: str, how: str) -> None:
        """A vehicle whose current item is past its goal's waypoint reached its goal (PX4
        moves on only from a reached item), even if no sample showed it (heard again after
        a loss, or stopped at once by a hold): counted so; ``how`` says when."""
        run, link = self.runs[aid], self.require_link()
        if run.sysid not in link.sysids():
            return
        mission, snap = run.mission, link.snapshot(run.sysid)
        if mission is None or run.goal_reached or snap.mission_seq <= mission.goal_seq:
            return
        run.goal_reached = True
        self.reached_goals.add(mission.goal)
        d = math.dist(snap.p_world_m, mission.goal_m) if snap.p_world_m else math.nan
        self.bus.emit(ev.Info(message=f"{aid}: past its goal {mission.goal} {how}: "
                              "the goal counts reached"))  # fmt: skip
        self.bus.emit(ev.GoalReached(agent=aid, goal=mission.goal, distance_m=d))

    def landing_now(self, aid: str) -> bool:
        """The vehicle is in its landing: AUTO.LAND, or its mission's landing item current
        (False for one never heard)."""
        run, link = self.runs[aid], self.require_link()
        if run.sysid not in link.sysids():
            return False
        snap, mission = link.snapshot(run.sysid), run.mission
        if snap.on_ground:
            return False
        if snap.mode == "AUTO.LAND":
            return True
        return (
            snap.mode == "AUTO.MISSION"
            and mission is not None
            and 0 <= snap.mission_seq < len(mission.items)
            and mission.items[snap.mission_seq].command == MAV_CMD_NAV_LAND
        )

    def vehicle_under(self, aid: str, within_m: float | None = None) -> tuple[str, float] | None:
        """The vehicle (flying, landed or a wreck) a straight descent of ``aid`` would pass
        closer than ``within_m`` to, horizontally (default: the separation); or a lost one
        that may stand at its goal under it (within the separation: its place is a guess)."""
        where = self._known_positions()
        if aid not in where:
            return None
        limit_m = self.mission.flight.separation_m if within_m is None else within_m
        under = landing_blocker(aid, where, limit_m)
        return under if under is not None else self._lost_one_under(aid, where[aid])

    def _lost_one_under(self, aid: str, p_m: Vec3) -> tuple[str, float] | None:
        """A lost vehicle that may stand at its goal within the separation of a straight
        descent of ``aid`` from ``p_m`` (its place is a guess, so the whole separation)."""
        maybe = {aid: p_m, **self.lost_goal_places()}
        return landing_blocker(aid, maybe, self.mission.flight.separation_m)

    def _known_positions(self) -> dict[str, Vec3]:
        link = self.require_link()
        heard = set(link.sysids())
        return {
            a: p for a, r in self.runs.items()
            if r.sysid in heard and (p := link.snapshot(r.sysid).p_world_m) is not None
        }  # fmt: skip

    def lost_goal_places(self) -> dict[str, Vec3]:
        """Where each lost vehicle may have landed unheard: its goal (PX4 flies a mission on
        when the link is lost), as a place under any height."""
        return {
            f"{a} (lost; it may have landed at {r.mission.goal})": (*r.mission.goal_m[:2], -1e9)
            for a, r in self.runs.items()
            if r.lost and not r.returned and r.mission is not None and not r.landed
        }

    def hold_for_good(self, aid: str, why: str) -> None:
        """Hold one vehicle (in the air: AUTO.LOITER) and never re-use it; a refused or
        unanswered hold is an Alert naming the vehicle and the result, nothing more. One
        already landing with nothing under it lands on (the safest end for a vehicle that
        is not re-used)."""
        run, link = self.runs[aid], self.require_link()
        self.taken_over([aid])
        run.held = True
        if self.landing_now(aid) and self.vehicle_under(aid) is None:
            self.bus.emit(ev.Alert(message=f"{aid} (system id {run.sysid}) {why}; "
                                   "it is landing: it lands"))  # fmt: skip
            self.changed()
            return
        self.bus.emit(ev.Alert(message=f"{aid} (system id {run.sysid}) {why}"))
        try:
            snap = link.snapshot(run.sysid)
            if snap.armed or not snap.on_ground:  # armed on a pad it may lift off any moment
                link.hold(run.sysid)
        except GcsError as exc:
            self.bus.emit(ev.CommandResult(
                action="hold", agent=aid, sysid=run.sysid, ok=False, message=str(exc)))  # fmt: skip
            self.bus.emit(ev.Alert(message=f"{aid} (system id {run.sysid}) not held: {exc}"))
        self.changed()

    def land_held(self, patience_s: float) -> list[str]:
        """Land the held vehicles still in the air (said in an Alert) and wait for them;
        returns the ones told to land and not on the ground within ``patience_s``. One with
        a vehicle under it (or a lost one's goal) is not landed: it is left hovering
        (``left_hovering``, said in an Alert). With ``at_goal = "hover"``
        the vehicles hovering at their goals are landed too, but only where a straight
        descent meets flat ground; the others stay hovering (said in an Alert)."""
        link = self.require_link()
        heard = set(link.sysids())
        hover = self.mission.flight.at_goal == "hover"
        up = [
            a
            for a, r in self.runs.items()
            if (r.held or (hover and r.assigned and r.goal_reached)) and not r.crashed
            and r.sysid in heard and not link.snapshot(r.sysid).on_ground
        ]  # fmt: skip
        if hover:
            up = self._without_unsafe_hover_landings(up)
        if not up:
            return []
        # never onto another vehicle: one with a vehicle under it holds where it is
        where = self._known_positions()
        placed = [a for a in up if a in where]  # no position known: nothing known under it
        _clear, blocked = split_landings(placed, where, self.mission.flight.separation_m)
        maybe = {**{a: where[a] for a in placed}, **self.lost_goal_places()}
        _clear, guessed = split_landings(
            [a for a in placed if a not in blocked], maybe, self.mission.flight.separation_m
        )
        up = [a for a in up if a not in blocked and a not in guessed]
        for a, (under, h_m) in blocked.items():
            self.bus.emit(ev.Alert(message=f"{a} not landed: {under} is {h_m:.2f} m under it"))
        for a, (under, _h_m) in guessed.items():  # safe where it hovers: the operator lands it
            self.left_hovering.add(a)
            self.bus.emit(ev.Alert(message=f"{a} left hovering: {under}"))
        if up:
            self.bus.emit(ev.Alert(message=f"the flight is over: landing held {', '.join(up)}"))
            self.land_all(up)

        def airborne() -> list[str]:
            return [a for a in up if not link.snapshot(self.runs[a].sysid).on_ground]

        if up:
            self.wait(lambda: not airborne(), patience_s)
        # a second look once those are down: a vehicle with only landed ones near its way
        # down, none closer than the contact distance, lands beside them
        beside = [a for a in blocked if self._lands_beside_landed(a)]
        if beside:
            self.bus.emit(ev.Alert(message=f"landing {', '.join(beside)} beside landed vehicles"))
            self.land_all(beside)
            up += beside
            self.wait(lambda: not airborne(), patience_s)
        # the ones still blocked hover where they are, safe: the operator lands them
        self.left_hovering.update(a for a in blocked if a not in beside)
        return airborne()

    def _lands_beside_landed(self, aid: str) -> bool:
        """Nothing in the air under ``aid`` within the separation, and nothing at all (on
        the ground included) within the contact distance of its way down."""
        link = self.require_link()
        where = self._known_positions()
        if aid not in where:
            return False
        flying = {
            a: p for a, p in where.items()
            if a == aid or not link.snapshot(self.runs[a].sysid).on_ground
        }  # fmt: skip
        flight = self.mission.flight
        contact_m = 2.0 * flight.body_radius_m + 0.1
        return (
            landing_blocker(aid, flying, flight.separation_m) is None
            and landing_blocker(aid, where, contact_m) is None
            and self._lost_one_under(aid, where[aid]) is None
        )

    def _without_unsafe_hover_landings(self, up: list[str]) -> list[str]:
        """``up`` less the vehicles hovering at their goals over an edge or an overhang."""
        from gcs.planning.deconflict.refuse import lands_flat

        link, world = self.require_link(), self.world()
        keep = []
        for a in up:
            run, p_m = self.runs[a], link.snapshot(self.runs[a].sysid).p_world_m
            if run.held or p_m is None or lands_flat(self.mission, world, p_m):
                keep.append(a)
                continue
            goal = run.goal.id if run.goal is not None else "its goal"
            why = "a descent there meets an edge or an overhang"
            self.bus.emit(ev.Alert(message=f"{a} stays hovering at {goal}: {why}"))
        return keep

    def all_landed(self) -> bool:
        """Every vehicle that was armed is on the ground again (or out of contact)."""
        link = self.require_link()
        heard = set(link.sysids())
        return all(
            r.lost or r.crashed or r.sysid not in heard or link.snapshot(r.sysid).on_ground
            for r in self.runs.values()
        )
