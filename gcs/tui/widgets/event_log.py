"""The event log: STATUSTEXT, command results, warnings and errors, newest at the bottom."""

from __future__ import annotations

import time
from collections.abc import Callable

from rich.text import Text
from textual.widgets import RichLog

from gcs.tui.view_models import LogEntry

LEVEL_STYLES = {
    "info": ("·", ""),
    "ok": ("✓", "green"),
    "warn": ("!", "yellow"),
    "error": ("✗", "bold red"),
    "status": ("»", "cyan"),
}


def format_entry(entry: LogEntry, stamp: str) -> Text:
    """One log line: time, level mark, vehicle and text."""
    mark, style = LEVEL_STYLES[entry.level]
    who = f"[{entry.sysid}] " if entry.sysid is not None else ""
    return Text.assemble(
        (f"{stamp} ", "dim"), (f"{mark} ", style), (who, "bold"), (entry.text, style)
    )


class EventLog(RichLog):
    """RichLog that also keeps the plain lines (tests and the report read them)."""

    def __init__(
        self,
        *,
        id: str | None = None,
        clock: Callable[[], str] | None = None,
        max_lines: int = 2000,
    ) -> None:
        super().__init__(
            id=id, max_lines=max_lines, min_width=20, wrap=True, markup=False, highlight=False
        )
        self.plain_lines: list[str] = []
        self._clock = clock or (lambda: time.strftime("%H:%M:%S"))

    def add(self, entry: LogEntry) -> None:
        """Append one entry."""
        line = format_entry(entry, self._clock())
        self.plain_lines.append(line.plain)
        if self.max_lines and len(self.plain_lines) > self.max_lines:
            del self.plain_lines[: -self.max_lines]
        self.write(line)
