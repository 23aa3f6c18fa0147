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


def blend(colour: str, background: str, weight: float) -> str:
    """``colour`` mixed into ``background`` (weight 1: colour, 0: background), as #rrggbb."""
    a = [int(colour[i : i + 2], 16) for i in (1, 3, 5)]
    b = [int(background[i : i + 2], 16) for i in (1, 3, 5)]
    mixed = (round(weight * x + (1.0 - weight) * y) for x, y in zip(a, b, strict=True))
    return "#" + "".join(f"{v:02x}" for v in mixed)
