"""The part of a routes mission that is left to fly: the goals not served yet, for the vehicles
still usable, from where they stand now (what re-routing plans).

Each vehicle starts where it is (on the ground, or holding in the air), with the flight time
its battery has left less the mission's reserve (a fraction of a full battery, so the derived
mission keeps no reserve of its own), and goes back to its own pad at the end (``return =
"start"``; :attr:`Remaining.ends_m` when that is not where it starts) or stays. Time windows
are shifted to the time now; a goal whose ``latest_s`` has passed is left out and named.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field

from gcs.mission.spec import Mission, Vec3


@dataclass(frozen=True)
class Remaining:
    """The mission left to fly, and the goals that can no longer be served in time."""

    mission: Mission
    too_late: tuple[str, ...]
    ends_m: dict[str, Vec3] = field(default_factory=dict)
    """Agent id -> its pad, where its route returns, when it starts elsewhere."""
    airborne: frozenset[str] = frozenset()
    """The agents that start in the air (no take-off)."""


def remaining_mission(
    mission: Mission,
    starts_m: Mapping[str, Vec3],
    goals: Sequence[str],
    elapsed_s: float,
    endurance_left_s: Mapping[str, float],
    airborne: Collection[str] = (),
) -> Remaining:
    """``starts_m``: agent id -> where it is (the usable vehicles only); ``goals``: the
    goals left; ``elapsed_s``: mission time now; ``endurance_left_s``: agent id -> the hover
    time its battery has left (missing: a full ``endurance_s``); ``airborne``: the agents
    holding in the air."""
    reserve = mission.flight.battery_reserve

    def usable_s(full_s: float, left_s: float) -> float:
        """Flight time left less the reserve (an endless battery stays endless)."""
        return left_s if not math.isfinite(full_s) else max(0.0, left_s - reserve * full_s)

    agents = tuple(
        dataclasses.replace(
            a,
            start_m=starts_m[a.id],
            endurance_s=usable_s(a.endurance_s, endurance_left_s.get(a.id, a.endurance_s)),
        )
        for a in mission.agents
        if a.id in starts_m
    )
    left, late = [], []
    wanted = set(goals)
    for g in mission.goals:
        if g.id not in wanted:
            continue
        if math.isfinite(g.latest_s) and g.latest_s < elapsed_s:
            late.append(g.id)
            continue
        left.append(
            dataclasses.replace(
                g,
                earliest_s=max(0.0, g.earliest_s - elapsed_s),
                latest_s=g.latest_s - elapsed_s,
            )
        )
    flight = dataclasses.replace(mission.flight, battery_reserve=0.0)
    rest = dataclasses.replace(mission, agents=agents, goals=tuple(left), flight=flight)
    ends = {
        a.id: a.start_m
        for a in mission.agents
        if a.id in starts_m and a.return_to == "start" and starts_m[a.id] != a.start_m
    }
    return Remaining(rest, tuple(late), ends, frozenset(airborne) & set(starts_m))
