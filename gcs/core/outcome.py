"""The outcome of a flight as a typed value: success, goals served with losses, or failed.

The fleet core produces a :class:`FlightResult` from its records; ``gcs fly`` turns its
:class:`Outcome` into the exit code, the report writes its value under ``outcome``, the TUI
shows its reason. Nobody parses the reason: it is for people.

Rules: a flight whose vehicles all landed where they were told, with no vehicle crashed or
lost (one heard again after being lost and landed counts as accounted for), is a success
(exit 0). A flight in which some vehicle crashed or stayed lost is never a success: when
every goal ever assigned was still reached by some vehicle and every vehicle still in
contact landed, its goals were served with losses (exit 3); otherwise it failed (exit 1),
as does a timeout or a held vehicle that did not land.
"""

from __future__ import annotations

import enum
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from gcs.core.monitor import VehicleRun


class Outcome(enum.StrEnum):
    """How a flight ended (the value is report.json's ``outcome``)."""

    SUCCESS = "success"
    SERVED_WITH_LOSSES = "served_with_losses"
    FAILED = "failed"

    @property
    def exit_code(self) -> int:
        """``gcs fly``'s exit code: 0 success, 3 served with losses, 1 failed."""
        return {Outcome.SUCCESS: 0, Outcome.SERVED_WITH_LOSSES: 3, Outcome.FAILED: 1}[self]


class Ending(enum.StrEnum):
    """Why the monitoring of a flight stopped (what callers branch on, never the reason)."""

    FINISHED = "finished"
    """Every assigned vehicle was done (landed, dropped out or held)."""
    TIMED_OUT = "timed_out"
    """The flight did not finish within its time limit (the vehicles are then landed)."""
    HELD_NOT_LANDED = "held_not_landed"
    """Done, but a held vehicle did not land within the patience given."""
    NOT_FLOWN = "not_flown"
    """The flight ended outside the monitoring (an error, an interrupt)."""


@dataclass(frozen=True)
class Loss:
    """One vehicle the flight lost: crashed, or lost and never heard again."""

    agent: str
    sysid: int
    what: str
    """"crashed" or "lost"."""
    detail: str = ""
    """The vehicle's own word (its crash STATUSTEXT) or how long it was silent."""

    def describe(self) -> str:
        """E.g. "A2 crashed (landing at T1: body touched occupied voxel [31, 38, 6])"."""
        return f"{self.agent} {self.what}" + (f" ({self.detail})" if self.detail else "")


@dataclass(frozen=True)
class FlightResult:
    """What the fleet core says about a finished flight."""

    outcome: Outcome
    reason: str
    """For people; never parsed."""
    losses: tuple[Loss, ...] = ()
    ending: Ending = Ending.FINISHED

    @property
    def timed_out(self) -> bool:
        """The flight did not finish within its time limit (the vehicles are then landed)."""
        return self.ending is Ending.TIMED_OUT

    @property
    def goals_served(self) -> bool:
        """Every goal was served (success or served with losses)."""
        return self.outcome is not Outcome.FAILED

    def __iter__(self) -> Iterator[object]:
        """Unpacks as ``(goals_served, reason)``, the shape fly_until_done returned before
        the outcome was typed (callers that only need those two)."""
        return iter((self.goals_served, self.reason))


def losses_of(runs: Sequence[VehicleRun]) -> tuple[Loss, ...]:
    """Every vehicle crashed, or lost and not heard again, in agent order."""
    out = []
    for r in runs:
        if r.crashed:
            where = f"{r.crash_phase}: " if r.crash_phase and r.crash_text else r.crash_phase
            out.append(Loss(r.agent.id, r.sysid, "crashed", f"{where}{r.crash_text or ''}"))
        elif r.lost and not r.returned:
            out.append(Loss(r.agent.id, r.sysid, "lost", "no heartbeat"))
    return tuple(out)


def _down(r: VehicleRun, hovering: Sequence[str]) -> bool:
    """Done with its mission: landed, crashed, lost, or left hovering at its goal."""
    return r.landed or r.crashed or r.lost or r.agent.id in hovering


def goals_served(
    assigned: Sequence[VehicleRun],
    reached_goals: set[str],
    reassigned: bool,
    hovering: Sequence[str] = (),
) -> bool:
    """Every goal ever assigned was reached by some vehicle, and every assigned vehicle
    still in contact landed (without re-assignment: each at its own goal) or, with
    ``at_goal = "hover"``, was left hovering at its goal (``hovering``)."""

    def down(r: VehicleRun) -> bool:
        return _down(r, hovering)

    if not reassigned:
        return all(r.goal_reached for r in assigned) and all(down(r) for r in assigned)
    served = {
        g for r in assigned for g in [r.goal.id if r.goal else ""] + [h[0] for h in r.history]
    }
    served.discard("")
    return served <= reached_goals and all(down(r) for r in assigned)


def judge(
    runs: Sequence[VehicleRun],
    reached_goals: set[str],
    reassign_reasons: Sequence[str],
    *,
    timed_out_s: float | None = None,
    not_landed: Sequence[str] = (),
    landing_patience_s: float = 0.0,
    hovering: Sequence[str] = (),
    unserved: Sequence[str] | None = None,
) -> FlightResult:
    """The outcome of a flight from the core's records (see the module's rules);
    ``hovering``: vehicles of an ``at_goal = "hover"`` mission left hovering at their goals
    because no safe landing was under them; ``unserved``: a routes mission's goals not served
    (None: a one-to-one mission, whose goals are the vehicles' goals)."""
    losses = losses_of(runs)
    if timed_out_s is not None:
        reason = f"timed out after {timed_out_s:g} s"
        return FlightResult(Outcome.FAILED, reason, losses, Ending.TIMED_OUT)
    assigned = [r for r in runs if r.assigned]
    if unserved is None:
        served = goals_served(assigned, reached_goals, bool(reassign_reasons), hovering)
    else:
        served = not unserved and all(_down(r, hovering) for r in assigned)
    if not served:
        faulted = [r.agent.id for r in assigned if r.crashed or r.lost]
        parts = [f"vehicle(s) {', '.join(faulted)} crashed or were lost"] if faulted else []
        parts += [f"goal(s) not served: {', '.join(unserved)}"] if unserved else []
        reason = "; ".join(parts) or "not every goal was reached"
        outcome = Outcome.FAILED
    elif losses:
        reason = "goals served, with losses: " + "; ".join(x.describe() for x in losses)
        outcome = Outcome.SERVED_WITH_LOSSES
        if hovering:
            reason = f"{reason}; {', '.join(hovering)} left hovering (no safe landing)"
    elif reassign_reasons:
        again = "re-assignment" if unserved is None else "re-routing"
        reason = f"every goal reached after {again} ({'; '.join(reassign_reasons)})"
        outcome = Outcome.SUCCESS
    else:
        reason, outcome = "every assigned vehicle reached its goal and landed", Outcome.SUCCESS
        if unserved is not None:
            reason = "every goal of the routes was served and every vehicle landed"
        if hovering:
            reason = f"every goal reached; {', '.join(hovering)} left hovering (no safe landing)"
    if not_landed:
        names, wait_s = ", ".join(not_landed), round(landing_patience_s)
        reason = f"{reason}; held vehicle(s) {names} did not land within {wait_s} s"
        return FlightResult(Outcome.FAILED, reason, losses, Ending.HELD_NOT_LANDED)
    return FlightResult(outcome, reason, losses)


def failed(reason: str) -> FlightResult:
    """A flight that failed outside the monitoring (an error, an interrupt)."""
    return FlightResult(Outcome.FAILED, reason, ending=Ending.NOT_FLOWN)
