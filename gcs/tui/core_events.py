"""Log lines of the ground-station core's typed events (what the event log shows)."""

from __future__ import annotations

from gcs.core import events as ev
from gcs.core.outcome import FlightResult, Outcome
from gcs.tui.view_models import LogEntry, LogLevel

_SEVERITY_LEVEL: dict[int, LogLevel] = {0: "error", 1: "error", 2: "error", 3: "error", 4: "warn"}
_ENDED_LEVEL: dict[Outcome, LogLevel] = {
    Outcome.SUCCESS: "ok",
    Outcome.SERVED_WITH_LOSSES: "warn",
    Outcome.FAILED: "error",
}


def outcome_entry(result: FlightResult) -> LogEntry:
    """The log line of a flight's outcome (the TUI says it once every vehicle is done)."""
    text = f"flight over ({result.outcome}): {result.reason}"
    return LogEntry(_ENDED_LEVEL[result.outcome], text)


def entry_of(event: ev.Event) -> LogEntry | None:
    """The log line of a core event (None for the ones the table already shows)."""
    if isinstance(event, ev.Info):
        return LogEntry("info", event.message)
    if isinstance(event, ev.Alert):
        return LogEntry("warn", event.message)
    if isinstance(event, ev.VehiclesConnected):
        pairs = ", ".join(f"{a}={s}" for a, s in event.sysid_of.items())
        return LogEntry("ok", f"vehicles connected: {pairs}")
    if isinstance(event, ev.MissionUploaded):
        text = f"{event.agent}: mission accepted, {event.items} items, {event.retries} retries"
        return LogEntry("ok", text, event.sysid)
    if isinstance(event, ev.CommandResult):
        level: LogLevel = "ok" if event.ok else "error"
        text = f"{event.agent}: {event.action} " + (
            "ok" if event.ok else f"failed: {event.message}"
        )
        return LogEntry(level, text, event.sysid)
    if isinstance(event, ev.GoalReached):
        return LogEntry("ok", f"{event.agent} reached {event.goal} ({event.distance_m:.2f} m)")
    if isinstance(event, ev.Landed):
        return LogEntry("ok", f"{event.agent} landed", event.sysid)
    if isinstance(event, ev.StatusText):
        severity: LogLevel = _SEVERITY_LEVEL.get(event.severity, "status")
        return LogEntry(severity, event.text, event.sysid)
    if isinstance(event, ev.VehicleCrashed):
        return LogEntry("error", f"{event.agent} CRASHED", event.sysid)
    if isinstance(event, ev.VehicleLost):
        return LogEntry("error", f"{event.agent}: link lost ({event.silent_s:.1f} s)", event.sysid)
    if isinstance(event, ev.Reassigned):
        new = ", ".join(f"{a}-{g}" for a, g in event.new_assignment.items())
        old = ", ".join(f"{a}-{g}" for a, g in event.old_assignment.items()) or "none"
        text = f"re-assigned ({event.reason}): {new}, total {event.total_cost:.4f} (was {old})"
        text += "".join(f"; {a} failed ({why}), held" for a, why in sorted(event.failed.items()))
        return LogEntry("warn", text)
    if isinstance(event, ev.SeparationWarning | ev.SeparationHold | ev.SeparationRelease):
        level = "ok" if isinstance(event, ev.SeparationRelease) and event.ok else "warn"
        sysid = None if isinstance(event, ev.SeparationWarning) else event.sysid
        return LogEntry(level, ev.separation_line(event), sysid)
    if isinstance(event, ev.FlightEnded):
        return LogEntry(
            _ENDED_LEVEL[event.outcome], f"flight ended ({event.outcome}): {event.reason}"
        )
    return None
