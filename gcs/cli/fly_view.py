"""What ``gcs fly`` shows while it flies: rich progress bars on a terminal, plain lines else.

One bar per assigned vehicle (distance flown of the planned route, distance to go, mode);
every other core event is printed as one line.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any, TextIO

from gcs.core import events as ev
from gcs.core.outcome import Outcome

_PLAIN_PROGRESS_PERIOD_S = 2.0
_REPEAT_WINDOW_S = 10.0
"""An identical STATUSTEXT from the same vehicle within this window is counted, not shown."""


class RepeatFilter:
    """Folds a vehicle's repeated STATUSTEXT (e.g. one per arming retry) into one line."""

    def __init__(self, window_s: float = _REPEAT_WINDOW_S) -> None:
        self.window_s = window_s
        self._last: dict[int, tuple[str, float, int]] = {}

    def line(self, event: ev.Event, now_s: float) -> str | None:
        """The line to show for an event, or None while it only repeats the last one."""
        line = describe(event)
        if not isinstance(event, ev.StatusText) or line is None:
            return line
        text, shown_s, repeats = self._last.get(event.sysid, ("", -math.inf, 0))
        if event.text == text and now_s - shown_s < self.window_s:
            self._last[event.sysid] = (text, shown_s, repeats + 1)
            return None
        self._last[event.sysid] = (event.text, now_s, 0)
        if event.text == text and repeats:
            return f"{line} (again; {repeats} more in the last {now_s - shown_s:.0f} s)"
        return line


def describe(event: ev.Event) -> str | None:
    """One line for an event (None for those shown otherwise or not at all)."""
    if isinstance(event, ev.Info | ev.Alert):
        return event.message if isinstance(event, ev.Info) else f"WARNING: {event.message}"
    if isinstance(event, ev.VehiclesConnected):
        return "vehicles: " + ", ".join(f"{a}=sys{s}" for a, s in event.sysid_of.items())
    if isinstance(event, ev.PlanReady):
        pairs = ", ".join(f"{a}->{g}" for a, g in event.assignment.items())
        line = f"assignment: {pairs} (total cost {event.total_cost:.4f})"
        if event.unserved_goals:
            line += f"; unserved goals: {', '.join(event.unserved_goals)}"
        if event.unassigned_agents:
            line += f"; agents without a goal: {', '.join(event.unassigned_agents)}"
        return line
    if isinstance(event, ev.RoutesReady):
        routes = "; ".join(f"{a}: {' '.join(g)}" for a, g in event.routes.items())
        line = f"routes: {routes} (planned end {event.makespan_s:.0f} s)"
        if event.unserved_goals:
            line += f"; unserved goals: {', '.join(event.unserved_goals)}"
        return line
    if isinstance(event, ev.Rerouted):
        routes = "; ".join(f"{a}: {' '.join(g)}" for a, g in event.routes.items())
        left = f"; unserved {', '.join(event.unserved_goals)}" if event.unserved_goals else ""
        return f"RE-ROUTED ({event.reason}): {routes}{left}"
    if isinstance(event, ev.GoalServed):
        return f"{event.agent}: served {event.goal} at {event.t_served_s:.1f} s"
    if isinstance(event, ev.MissionUploaded):
        return f"{event.agent}: mission of {event.items} items accepted ({event.retries} retries)"
    if isinstance(event, ev.CommandResult):
        return None if event.ok else f"{event.agent}: {event.action} failed: {event.message}"
    if isinstance(event, ev.GoalReached):
        return f"{event.agent}: reached {event.goal} ({event.distance_m:.3f} m)"
    if isinstance(event, ev.Landed):
        return f"{event.agent}: landed"
    if isinstance(event, ev.StatusText):
        return f"sys{event.sysid}: {event.text}"
    if isinstance(event, ev.VehicleCrashed):
        return f"{event.agent} (sys{event.sysid}): CRASHED"
    if isinstance(event, ev.VehicleLost):
        return f"{event.agent} (sys{event.sysid}): no heartbeat for {event.silent_s:.1f} s"
    if isinstance(event, ev.Reassigned):
        pairs = ", ".join(f"{a} -> {g}" for a, g in sorted(event.new_assignment.items()))
        left = f"; unserved {', '.join(event.unserved_goals)}" if event.unserved_goals else ""
        failed = "".join(f"; {a} failed ({why}), held" for a, why in sorted(event.failed.items()))
        return (
            f"RE-ASSIGNED ({event.reason}): {pairs}{left}{failed} (planned in {event.plan_s:.2f} s)"
        )
    if isinstance(event, ev.VehicleReturned):
        return f"{event.agent} (system id {event.sysid}) is heard again"
    if isinstance(event, ev.SeparationWarning | ev.SeparationHold | ev.SeparationRelease):
        return ev.separation_line(event)
    if isinstance(event, ev.SeparationStalemate):
        return f"{event.agent}: still blocked by {event.blocked_by} after {event.held_s:.0f} s"
    if isinstance(event, ev.FlightEnded):
        return f"flight {_ENDED[event.outcome]}: {event.reason}"
    return None


_ENDED = {
    Outcome.SUCCESS: "succeeded",
    Outcome.SERVED_WITH_LOSSES: "NOT a success",
    Outcome.FAILED: "failed",
}


class PlainView:
    """Event lines, and a progress line per vehicle every few seconds when it changed."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self._last: dict[str, float] = {}
        self._last_line: dict[str, str] = {}
        self._repeats = RepeatFilter()

    def __call__(self, event: ev.Event) -> None:
        if isinstance(event, ev.Progress):
            now = time.monotonic()
            if now - self._last.get(event.agent, 0.0) < _PLAIN_PROGRESS_PERIOD_S:
                return
            line = f"{event.agent}: {event.mode}, {_fmt_m(event.distance_to_go_m)} to go"
            if self._last_line.get(event.agent) == line:
                return  # nothing new (a vehicle waiting at its goal or on the ground)
            self._last[event.agent], self._last_line[event.agent] = now, line
        else:
            line = self._repeats.line(event, time.monotonic()) or ""
        if line:
            print(line, file=self.stream, flush=True)

    def close(self) -> None:
        """Nothing to release."""


class RichView:
    """rich progress bars (one per vehicle) with event lines above them."""

    def __init__(self, stream: TextIO) -> None:
        from rich.console import Console
        from rich.progress import BarColumn, Progress, TextColumn

        self.console = Console(file=stream)
        self.progress = Progress(
            TextColumn("{task.fields[agent]:<6}"),
            BarColumn(),
            TextColumn("{task.fields[to_go]:>9} to go"),
            TextColumn("{task.fields[mode]}"),
            console=self.console,
            transient=False,
        )
        self._tasks: dict[str, Any] = {}
        self._totals: dict[str, float] = {}
        self._repeats = RepeatFilter()
        self.progress.start()

    def __call__(self, event: ev.Event) -> None:
        if isinstance(event, ev.Progress):
            self._update(event)
            return
        line = self._repeats.line(event, time.monotonic())
        if line:
            self.progress.console.print(line, markup=False, highlight=False)

    def _update(self, event: ev.Progress) -> None:
        dtg = event.distance_to_go_m
        if event.agent not in self._tasks:
            total = dtg if math.isfinite(dtg) and dtg > 0 else 1.0
            self._totals[event.agent] = total
            self._tasks[event.agent] = self.progress.add_task(
                event.agent, total=total, agent=event.agent, to_go="", mode=""
            )
        total = self._totals[event.agent]
        done = total - dtg if math.isfinite(dtg) else 0.0
        self.progress.update(
            self._tasks[event.agent],
            completed=max(0.0, min(total, done)),
            to_go=_fmt_m(dtg),
            mode=event.mode,
        )

    def close(self) -> None:
        """Stop the live display."""
        self.progress.stop()


def make_view(stream: TextIO | None = None) -> PlainView | RichView:
    """Rich bars on a terminal, plain lines otherwise."""
    out = stream or sys.stderr
    return RichView(out) if out.isatty() else PlainView(out)


def _fmt_m(value: float) -> str:
    return f"{value:.2f} m" if math.isfinite(value) else "?"
