"""Pausing the fleet for a re-routing in the air, and letting it fly on when there is none
(a mixin of :class:`gcs.core.fleet.FleetCore`, used by :mod:`gcs.core.fleet_reroute`).

As PX4's Hold: each vehicle on its route goes to AUTO.LOITER and brakes to a stop, so that the
re-routing plans from where it stands still, not from where it was a few seconds ago. A
vehicle that does not hold would fly on unplanned among the new routes: then there is no
re-routing in the air at all, and the others fly on.
"""

from __future__ import annotations

import contextlib
import math
import time
from typing import TYPE_CHECKING

from gcs.core import events as ev
from gcs.core.fleet_commands import FleetCommands
from gcs.errors import GcsError

if TYPE_CHECKING:
    from gcs.core.route_service import RouteService

REROUTE_SETTLE_S = 4.0
"""Longest wait for the paused vehicles to stand still before re-routing them, s."""
SETTLED_MPS = 0.3
"""Speed under which a paused vehicle counts as standing still, m/s."""


class ReroutePause(FleetCommands):
    """Hold the vehicles on their routes, and resume them (its state lives in FleetCore)."""

    route_service: RouteService | None

    def _pause_for_reroute(self, reason: str) -> list[str] | None:
        """Hold every usable vehicle on its route, in the air or armed on its pad, and wait
        until each reports AUTO.LOITER and stands still; the agents paused. Not paused: those
        landing or landed, and those whose route is done without a way home (hovering at
        its end): they stay where they are. None (an Alert says why, the paused fly on) when
        a vehicle does not hold within REROUTE_SETTLE_S: it would fly on unplanned."""
        link, routes = self.require_link(), self.route_service
        assert routes is not None
        heard = set(link.sysids())

        def on_route(aid: str) -> bool:
            run = self.runs[aid]
            snap = link.snapshot(run.sysid)
            done = all(g in routes.served for g in routes.route(aid))
            if run.landed or (done and run.agent.return_to != "start"):
                return False
            return (snap.armed or not snap.on_ground) and not self.landing_now(aid)

        chosen = [
            aid for aid, run in self.runs.items()
            if run.sysid in heard and not (run.crashed or run.lost or run.held) and on_route(aid)
        ]  # fmt: skip
        if not chosen:
            return []
        self.bus.emit(ev.Info(message=f"{reason}: {', '.join(chosen)} hold to re-route"))
        with contextlib.suppress(GcsError):
            self.for_each(chosen, lambda a: link.hold(self.runs[a].sysid), "hold", strict=True)
        deadline = time.monotonic() + REROUTE_SETTLE_S
        while True:
            snaps = [link.snapshot(self.runs[a].sysid) for a in chosen]
            loose = [
                a for a, sn in zip(chosen, snaps, strict=True)
                if sn.mode != "AUTO.LOITER" or sn.v_world_mps is None
                or math.hypot(*sn.v_world_mps) >= SETTLED_MPS
            ]  # fmt: skip
            if not loose or time.monotonic() >= deadline:
                break
            time.sleep(0.1)
        unheld = [a for a, sn in zip(chosen, snaps, strict=True) if sn.mode != "AUTO.LOITER"]
        if unheld:
            self.bus.emit(ev.Alert(message=f"{reason}: {', '.join(unheld)} did not hold: "
                                   "no re-routing in the air"))  # fmt: skip
            self._resume_paused(chosen, f"{reason}: ")
            return None
        return chosen

    def _resume_paused(self, paused: list[str], why: str) -> None:
        """The paused vehicles without a new route fly on with the mission they had (the
        item they paused in starts again: a hold or a pad delay is waited in full)."""
        link = self.require_link()
        again = [
            a for a in paused
            if not self.runs[a].held and link.snapshot(self.runs[a].sysid).mode == "AUTO.LOITER"
        ]  # fmt: skip
        if again:
            self.bus.emit(ev.Info(message=f"{why}{', '.join(again)} fly on their routes"))
            self.for_each(again, lambda a: link.resume_mission(self.runs[a].sysid), "resume")
