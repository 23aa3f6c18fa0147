"""Colours that tie one agent's path, marker and table row together."""

from __future__ import annotations

from collections.abc import Sequence

AGENT_COLOURS: tuple[str, ...] = (
    "#5fafff",
    "#87d75f",
    "#ffaf00",
    "#d787ff",
    "#00d7d7",
    "#ff87af",
    "#d7d75f",
    "#87afaf",
    "#ff8700",
    "#af87d7",
    "#5fd7af",
    "#d7af87",
    "#0087ff",
    "#afd700",
    "#ff5fd7",
    "#87d7ff",
)
UNKNOWN_COLOUR = "#ffffff"
QUIET_STYLE = "bold white on #870000"
LABELS = "123456789abcdefghijklmnopqrstuvwxyz"


def agent_colour(agents: Sequence[str], agent: str | None) -> str:
    """The colour of an agent (by its place in the mission), white when unknown."""
    if agent is None or agent not in agents:
        return UNKNOWN_COLOUR
    return AGENT_COLOURS[list(agents).index(agent) % len(AGENT_COLOURS)]


def vehicle_label(sysid: int) -> str:
    """One-character label of a vehicle on the map."""
    return LABELS[(sysid - 1) % len(LABELS)]
