"""How much of a large plan ``gcs plan`` prints as text: the first rows and columns of each
table, and a line saying what was left out and how to get all of it (``--json``).

A terminal table of thousands of rows is unreadable and slow to lay out (rich measures every
cell of every column); the JSON object has every entry.
"""

from __future__ import annotations

from collections.abc import Sequence

MAX_ROWS = 20
"""Rows of a table printed as text (agents of the cost matrix, assignments, schedules)."""
MAX_COLS = 10
"""Goal columns of the cost matrix printed as text."""
MAX_NAMES = 20
"""Names in one list line (unassigned agents, unserved goals)."""
MAX_LINES = 20
"""Lines of one kind (conflicts) printed as text."""
HOW_TO_GET_ALL = "gcs plan --json prints all of it"


def left_out(what: Sequence[tuple[int, int, str]]) -> str | None:
    """``(total, shown, noun)`` triples -> one line naming what was not printed (None if
    everything was)."""
    parts = [f"{total - shown} more {noun}" for total, shown, noun in what if total > shown]
    if not parts:
        return None
    return f"[dim]... {', '.join(parts)} not shown: {HOW_TO_GET_ALL}[/dim]"


def names_line(names: Sequence[str]) -> str:
    """At most MAX_NAMES names, comma-separated, and how many more."""
    shown = ", ".join(names[:MAX_NAMES])
    more = len(names) - MAX_NAMES
    return shown + (f" and {more} more ({HOW_TO_GET_ALL})" if more > 0 else "")
