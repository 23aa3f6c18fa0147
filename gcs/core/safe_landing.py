"""Which held vehicles may land straight down where they hover (pure: positions in, names
out). A landing descends vertically; a vehicle that another one stands or hovers under would
come down onto it. Such a vehicle is not landed: it keeps holding where it is (safe), the
flight says so, and the operator (or a re-plan) moves it."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

Vec3 = tuple[float, float, float]

UNDER_M = 0.1
"""A vehicle counts as under another when its centre is this much lower, m (two hovering at
about the same height descend side by side: no closer than they are)."""


def landing_blocker(
    agent: str, positions_m: Mapping[str, Vec3], separation_m: float
) -> tuple[str, float] | None:
    """The nearest other vehicle a straight descent of ``agent`` would pass closer than
    ``separation_m`` to (horizontally that close, and lower by ``UNDER_M``), with its
    horizontal distance; None when the way down is clear."""
    x, y, z = positions_m[agent]
    best: tuple[str, float] | None = None
    for other, (ox, oy, oz) in positions_m.items():
        if other == agent or oz > z - UNDER_M:
            continue
        h = math.hypot(ox - x, oy - y)
        if h < separation_m and (best is None or h < best[1]):
            best = (other, h)
    return best


def split_landings(
    agents: Sequence[str], positions_m: Mapping[str, Vec3], separation_m: float
) -> tuple[list[str], dict[str, tuple[str, float]]]:
    """The given agents split into those whose way down is clear and those blocked (agent ->
    the vehicle under it and its horizontal distance). ``positions_m``: every vehicle known,
    on the ground or in the air, wrecks included."""
    clear: list[str] = []
    blocked: dict[str, tuple[str, float]] = {}
    for agent in agents:
        under = landing_blocker(agent, positions_m, separation_m)
        if under is None:
            clear.append(agent)
        else:
            blocked[agent] = under
    return clear, blocked
