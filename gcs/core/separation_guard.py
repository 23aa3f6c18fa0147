"""The fleet core's side of the separation watch: link snapshots in, the watch's decisions
out as commands (hold: AUTO.LOITER; release: AUTO.MISSION, which goes on from the current
mission item, as PX4 does) and as typed events. The rules are in :mod:`gcs.core.separation`.

A vehicle's schedule lag (who is behind its schedule yields) comes from the plan's
deconfliction schedule (``PlanResult.deconfliction``: the predicted arrival at the goal from
the common start) and the vehicle's own clock since it was started; without a schedule (not
deconflicted, ``--no-deconflict``, a re-assigned vehicle) the rule is the deterministic one:
farther from its goal yields, then the later agent.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any

from gcs.core import events as ev
from gcs.core import separation as sep
from gcs.errors import GcsError
from gcs.mission.items import MAV_CMD_NAV_LAND
from gcs.planning.deconflict.profile import VehicleProfile

LANDING_PROFILE = VehicleProfile()
"""PX4's landing speed (MPC_LAND_SPEED), as the deconfliction predicts it."""

if TYPE_CHECKING:
    from gcs.core.fleet import FleetCore
    from gcs.core.monitor import VehicleRun
    from gcs.link.vehicle_state import VehicleSnapshot


class SeparationGuard:
    """Feeds a :class:`~gcs.core.separation.SeparationWatch` and acts on it for one core."""

    def __init__(self, core: FleetCore, *, enabled: bool = True, yields: bool = True) -> None:
        """``yields``: False when the vehicles avoid each other onboard (the mission's
        ``[sim] avoidance``): the watch then only warns and records, and never holds a
        vehicle for another (keeping apart is then the vehicles' own job, and a ground hold
        on a guess from constant velocities would fight their manoeuvres)."""
        flight = core.mission.flight
        self.core = core
        self.yields = yields
        self.body_radius_m = flight.body_radius_m
        contact_m = 2.0 * flight.body_radius_m + 0.1
        self.watch = sep.SeparationWatch(flight.separation_m, contact_m=contact_m, enabled=enabled)
        self._go_boot_s: dict[tuple[str, float], float] = {}
        """(agent, wall time of its start) -> its vehicle time when first seen started."""
        self._seen_holding: set[str] = set()
        """Held vehicles whose HEARTBEAT showed the hold (AUTO.LOITER) since."""

    def tick(self, now_unix_s: float) -> None:
        """One look at every vehicle heard and in contact: warn, hold, release."""
        core, link = self.core, self.core.link
        if link is None:
            return
        heard = set(link.sysids())
        bodies = []
        for order, (aid, run) in enumerate(core.runs.items()):
            if run.sysid not in heard or (run.lost and not run.returned):
                continue
            body = self._body(order, aid, run, link.snapshot(run.sysid))
            if body is not None:
                bodies.append(body)
        self._drop_overridden()
        for decision in self.watch.step(bodies, now_unix_s):
            self._act(decision)
        if self.watch.enabled:
            self._hold_blocked_landings()

    def _hold_blocked_landings(self) -> None:
        """A vehicle descending (its landing current) onto another one under it, flying,
        landed or wrecked, closer than the contact distance, is held for good: the watch's
        look-ahead ignores vehicles on the ground, and a landing never goes round them."""
        core = self.core
        for aid, run in core.runs.items():
            if run.held or run.crashed or run.lost or not core.landing_now(aid):
                continue
            under = core.vehicle_under(aid, self.watch.contact_m)
            if under is not None:
                core.count_goal_passed(aid, "before its landing")
                core.hold_for_good(aid, f"would land on {under[0]} ({under[1]:.2f} m under it)")

    def _drop_overridden(self) -> None:
        """A vehicle the watch held that was seen in AUTO.LOITER and is in another mode now
        was commanded by someone else (the operator, a landing, a new mission): the watch
        never releases it."""
        link = self.core.require_link()
        for aid in list(self.watch.held):
            mode = link.snapshot(self.core.runs[aid].sysid).mode
            if mode == "AUTO.LOITER":
                self._seen_holding.add(aid)
            elif aid in self._seen_holding:
                self.watch.forget(aid)
        self._seen_holding &= set(self.watch.held)

    def _body(
        self, order: int, aid: str, run: VehicleRun, snap: VehicleSnapshot
    ) -> sep.Body | None:
        if snap.p_world_m is None:
            return None
        flying_to_goal = (
            run.assigned and not run.held and not run.crashed and not run.goal_reached
            and snap.mode in ("AUTO.MISSION", "AUTO.LOITER")
        )  # fmt: skip
        resume = self._resume_velocity(run, snap) if aid in self.watch.held else None
        return sep.Body(
            agent=aid,
            order=order,
            p_m=snap.p_world_m,
            v_mps=snap.v_world_mps or (0.0, 0.0, 0.0),
            on_ground=snap.on_ground,
            can_yield=self.yields
            and flying_to_goal
            and snap.mode == "AUTO.MISSION"
            and run.distance_to_go > self.watch.separation_m,
            to_go_m=run.distance_to_go,
            lag_s=self._lag_s(aid, run),
            resume_v_mps=resume,
            finishing=self.yields
            and run.assigned
            and not run.held
            and not run.crashed
            and snap.mode == "AUTO.MISSION"
            and not snap.on_ground,
        )

    def _lag_s(self, aid: str, run: VehicleRun) -> float | None:
        """How far behind the plan's schedule the vehicle is (None: no schedule for it)."""
        plan = self.core.plan_result
        dec = plan.deconfliction if plan is not None else None
        if dec is None or not dec.enabled or run.mission_since_wall_s is not None:
            return None
        sched = dec.schedule.get(aid)
        if sched is None or not sched.waypoint_times_s:
            return None
        if run.started_wall_s is None or run.last_boot_s is None:
            return None
        go_s = self._go_boot_s.setdefault((aid, run.started_wall_s), run.last_boot_s)
        cruise = self.core.mission.flight.cruise_speed_mps
        elapsed_s = run.last_boot_s - go_s
        return sep.schedule_lag_s(elapsed_s, run.distance_to_go, cruise, sched.waypoint_times_s[-1])

    def _land_held_blocker(self, decision: sep.Stalemate) -> bool:
        """A vehicle held for good (never re-used) that stands in another's way is landed
        where it is, when nothing is under it, and the other stays held until its way is
        clear, instead of giving up the other's goal."""
        core = self.core
        blocker = core.runs[decision.blocked_by]
        link = core.require_link()
        if not blocker.held or blocker.crashed or link.snapshot(blocker.sysid).on_ground:
            return False
        if core.vehicle_under(decision.blocked_by) is not None:
            return False
        try:
            link.land(blocker.sysid)
        except GcsError as exc:
            core.bus.emit(ev.Alert(message=f"{decision.blocked_by} not landed: {exc}"))
            return False
        core.bus.emit(ev.Alert(message=f"{decision.blocked_by} (held) stands in "
                               f"{decision.agent}'s way: landing it there"))  # fmt: skip
        self.watch.held[decision.agent] = (decision.blocked_by, time.time())
        return True

    def _resume_velocity(self, run: VehicleRun, snap: VehicleSnapshot) -> sep.Vec3 | None:
        """What the vehicle flies when released: straight down at the landing speed when its
        current item is the landing at its goal (it descends from where it is, whatever the
        item's altitude), else cruise speed towards the current mission item."""
        m, p = run.mission, snap.p_world_m
        if m is None or p is None or not 0 <= snap.mission_seq < len(m.route_m):
            return None
        if (
            snap.mission_seq < len(m.items)
            and m.items[snap.mission_seq].command == MAV_CMD_NAV_LAND
        ):
            return (0.0, 0.0, -LANDING_PROFILE.land_speed_mps)
        target = m.route_m[snap.mission_seq]
        d = math.dist(p, target)
        if d < 1e-3:
            return None
        k = self.core.mission.flight.cruise_speed_mps / d
        return (k * (target[0] - p[0]), k * (target[1] - p[1]), k * (target[2] - p[2]))

    def _act(self, decision: sep.Decision) -> None:
        bus, runs = self.core.bus, self.core.runs
        if isinstance(decision, sep.Warning):
            gap = decision.distance_m - 2.0 * self.body_radius_m
            bus.emit(ev.SeparationWarning(
                agents=decision.agents, distance_m=decision.distance_m, body_gap_m=gap,
                separation_m=self.watch.separation_m, p_world_m=decision.p_m))  # fmt: skip
            return
        if isinstance(decision, sep.Stalemate):
            bus.emit(ev.SeparationStalemate(agent=decision.agent, sysid=runs[decision.agent].sysid,
                     blocked_by=decision.blocked_by, held_s=decision.held_s))  # fmt: skip
            if self._land_held_blocker(decision):
                return
            why = (
                f"blocked by {decision.blocked_by} standing in its way for {decision.held_s:.0f} s"
            )
            self.core.hold_for_good(decision.agent, f"{why}: holding it, not re-using it")
            return
        run = runs[decision.agent]
        link = self.core.require_link()
        try:
            if isinstance(decision, sep.Hold):
                link.hold(run.sysid)
            else:
                link.resume_mission(run.sysid)
            ok, message = True, ""
        except GcsError as exc:
            ok, message = False, str(exc)
            if isinstance(decision, sep.Hold):
                self.watch.held.pop(decision.agent, None)  # not held: nothing to release
        if isinstance(decision, sep.Hold):
            bus.emit(ev.SeparationHold(
                agent=decision.agent, sysid=run.sysid, yields_to=decision.yields_to,
                distance_m=decision.distance_m, predicted_min_m=decision.predicted_min_m,
                in_s=decision.in_s, ok=ok, message=message))  # fmt: skip
        else:
            bus.emit(ev.SeparationRelease(
                agent=decision.agent, sysid=run.sysid, held_s=decision.held_s, ok=ok,
                message=message))  # fmt: skip

    def summary(self) -> dict[str, Any]:
        """What report.json's ``separation_watch`` says: live minimum per pair (centres and
        bodies), the overall one, the counts of warnings, holds and releases."""
        w, r2 = self.watch, 2.0 * self.body_radius_m
        pairs = {
            f"{a}-{b}": {
                "min_centre_distance_m": m.distance_m,
                "min_body_gap_m": m.distance_m - r2,
                "t_unix_s": m.t_unix_s,
            }
            for (a, b), m in sorted(w.pair_min.items())
        }
        best = w.overall_min()
        return {
            "enabled": w.enabled,
            "separation_m": w.separation_m,
            "lookahead_s": w.lookahead_s,
            "warnings": w.warnings,
            "holds": w.holds,
            "releases": w.releases,
            "stalemates": w.stalemates,
            "still_held": sorted(w.held),
            "min_centre_distance_m": best[1].distance_m if best else None,
            "min_body_gap_m": best[1].distance_m - r2 if best else None,
            "min_pair": list(best[0]) if best else None,
            "min_t_unix_s": best[1].t_unix_s if best else None,
            "pairs": pairs,
        }
