"""The flight's supervisor: it owns the poll loop of a fleet core.

One poll reads every vehicle heard once (STATUSTEXTs, snapshot, new track samples), feeds
its :class:`gcs.core.monitor.VehicleRun` and emits what that implies; it also sends the
ground-station heartbeat (1 Hz), passes on the link's warnings and runs the separation
watch. :meth:`Supervisor.fly_until_done` polls until every assigned vehicle is done or the
time limit, acts on faults (re-assign, or land the others) and returns the flight's typed
result (:class:`gcs.core.outcome.FlightResult`: an Outcome, an Ending and a reason).
"""

from __future__ import annotations

import contextlib
import time
from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING

from gcs.core import events as ev
from gcs.core import outcome as oc
from gcs.errors import LinkError

if TYPE_CHECKING:
    from gcs.core.fleet import FleetCore
    from gcs.core.monitor import VehicleRun

HELD_LANDING_PATIENCE_S = 30.0
"""At least this long (else what is left of the flight's timeout) for the held vehicles to
land at the end of a flight, s."""
PROGRESS_PERIOD_S = 0.5
GCS_HEARTBEAT_PERIOD_S = 1.0
POLL_PERIOD_S = 0.05


class Supervisor:
    """The poll loop of one fleet core."""

    def __init__(self, core: FleetCore, *, period_s: float = POLL_PERIOD_S) -> None:
        self.core = core
        self.period_s = period_s
        """Pause between two polls of :meth:`wait`, s."""
        self.warnings: deque[str] = deque(maxlen=100)
        """Lines from the link's receive threads (dropped packets), emitted by poll()."""
        self._last_progress: dict[str, float] = {}
        self._last_gcs_heartbeat = 0.0
        self._deadline = 0.0
        """When the wait in progress times out (``time.monotonic``)."""

    def poll(self) -> None:
        """Run the poll checks, then read every vehicle's new state once (:meth:`read`)."""
        for check in list(self.core.poll_checks):
            check()
        self.read()

    def read(self) -> None:
        """Read every vehicle's new state once and emit what it implies."""
        core = self.core
        link = core.require_link()
        while self.warnings:
            core.bus.emit(ev.Alert(message=f"link: {self.warnings.popleft()}"))
        now = time.monotonic()
        if now - self._last_gcs_heartbeat >= GCS_HEARTBEAT_PERIOD_S:
            self._last_gcs_heartbeat = now
            with contextlib.suppress(LinkError):
                link.send_gcs_heartbeats()
        acc = core.mission.flight.acceptance_radius_m
        heard = set(link.sysids())
        for aid, run in core.runs.items():
            if run.sysid not in heard:
                continue
            for _t, severity, text in link.drain_statustexts(run.sysid):
                run.note_statustext(text)
                core.bus.emit(ev.StatusText(sysid=run.sysid, severity=severity, text=text))
            snap = link.snapshot(run.sysid)
            samples, run.track_len = link.track_from(run.sysid, run.track_len)
            was_airborne = run.airborne
            happened = run.update(snap, samples, acc, core.lost_after_s, now)
            routes = core.route_service
            since = run.started_wall_s if run.started_wall_s is not None else core.go_wall_s
            if routes is not None and since is not None:  # a spare: its clock from the go
                happened += routes.update(aid, samples, since, acc)
            for event in happened:
                core.bus.emit(event)
            if any(isinstance(e, ev.GoalReached) for e in happened) and run.goal is not None:
                core.reached_goals.add(run.goal.id)
            if happened or run.airborne != was_airborne:
                core.changed()
            due = now - self._last_progress.get(aid, 0.0) >= PROGRESS_PERIOD_S
            if run.assigned and (due or happened):
                self._last_progress[aid] = now
                core.bus.emit(run.progress(snap))
        core.separation.tick(time.time())

    def wait(
        self,
        until: Callable[[], bool],
        timeout_s: float,
        *,
        on_fault: Callable[[VehicleRun], None] | None = None,
        period_s: float | None = None,
        on_tick: Callable[[], None] | None = None,
    ) -> bool:
        """Poll until ``until()`` or timeout; True if the condition came true. ``on_fault``
        is called once for each vehicle that crashes or is lost meanwhile."""
        pause_s = self.period_s if period_s is None else period_s
        runs = self.core.runs
        self._deadline = time.monotonic() + timeout_s
        faulted = {a for a, r in runs.items() if r.crashed or r.lost}
        while True:
            self.poll()
            for aid, run in runs.items():
                if (run.crashed or run.lost) and aid not in faulted:
                    faulted.add(aid)
                    if on_fault is not None:
                        on_fault(run)
            if on_tick is not None:
                on_tick()
            if until():
                # until() may read the link after this tick's poll (a landing seen there and
                # not yet in the runs): read once more, so what ends the wait is recorded
                self.read()
                return True
            if time.monotonic() >= self._deadline:
                return False
            time.sleep(pause_s)

    def extend_wait(self, until_s: float) -> None:
        """The wait in progress lasts at least until ``until_s`` (``time.monotonic``): a
        re-routing in flight gives the new routes their time."""
        self._deadline = max(self._deadline, until_s)

    def fly_until_done(
        self,
        timeout_s: float,
        *,
        land_others_on_fault: bool = True,
        reassign: bool = False,
        land_patience_s: float | None = None,
        on_loss: Callable[[VehicleRun, str], None] | None = None,
    ) -> oc.FlightResult:
        """Monitor the flight until every assigned vehicle is done or the timeout.

        A vehicle that crashes or is lost is reported. With ``reassign`` the goals not yet
        reached are assigned again and the flight goes on (a vehicle heard again is held;
        freed vehicles take unserved goals); with ``on_loss`` that is called with the run and
        what happened (a routes mission re-routes in the air, :meth:`extend_wait` gives the
        new routes their time); otherwise, unless told to go on,
        every other vehicle is landed. At the end, held vehicles still in the air are landed
        and waited for (``land_patience_s``; default: what is left of the timeout, at least
        HELD_LANDING_PATIENCE_S); one that does not land fails the flight."""
        core = self.core

        def on_fault(run: VehicleRun) -> None:
            what = "crashed" if run.crashed else "was lost (no heartbeat)"
            core.bus.emit(ev.Alert(message=f"{run.agent.id} (system id {run.sysid}) {what}"))
            if reassign:
                core.reassign(f"{run.agent.id} {what}")
            elif on_loss is not None:
                on_loss(run, f"{run.agent.id} {what}")
            elif land_others_on_fault:
                core.bus.emit(ev.Alert(message="landing every other vehicle"))
                core.land_all()

        tick = core.tick_reassign if reassign else None
        deadline = time.monotonic() + timeout_s
        if not self.wait(core.done, timeout_s, on_fault=on_fault, on_tick=tick):
            core.bus.emit(ev.Alert(message=f"flight timed out after {timeout_s:g} s: landing"))
            return core.outcome(timed_out_s=timeout_s)
        patience_s = land_patience_s
        if patience_s is None:
            patience_s = max(HELD_LANDING_PATIENCE_S, deadline - time.monotonic())
        still_up = core.land_held(patience_s)
        return core.outcome(not_landed=still_up, landing_patience_s=patience_s)
