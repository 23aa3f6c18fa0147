"""The state of one vehicle's run, as two enums with explicit transitions (pure, no I/O).

:class:`Phase` is where the vehicle is in its current mission; it moves only along
``PHASE_MOVES`` (a new mission, :meth:`Phase.new_mission`, starts the phases again).
:class:`Standing` is what the ground station knows against the vehicle: crashed, lost,
heard again after being lost, held. Those are marks that are never taken back, and
"heard again" needs "lost" first. Any other change raises :class:`IllegalTransition`.
"""

from __future__ import annotations

import enum

from gcs.errors import GcsError


class IllegalTransition(GcsError):
    """A run was asked to change its state in a way the transition tables do not allow."""


class Phase(enum.Enum):
    """Where a vehicle is in its current mission: (seen in the air, goal reached, landed)."""

    PENDING = (False, False, False)
    """Not seen in the air on this mission yet."""
    EN_ROUTE = (True, False, False)
    """In the air, its goal not reached yet."""
    AT_GOAL = (True, True, False)
    """Its goal reached, still in the air."""
    REACHED_UNSEEN = (False, True, False)
    """Its goal reached without being seen in the air (a whole flight between two polls at
    a high --speed, or flown while no ground station ran)."""
    LANDED_SHORT = (False, False, True)
    """Landed without reaching its goal (told to land, or an earlier landing)."""
    LANDED_AT_GOAL = (False, True, True)
    """Reached its goal and landed."""

    @property
    def airborne(self) -> bool:
        """Seen in the air and not landed since."""
        return self.value[0]

    @property
    def goal_reached(self) -> bool:
        """The goal of the current mission was reached."""
        return self.value[1]

    @property
    def landed(self) -> bool:
        """Landed after flying the current mission."""
        return self.value[2]

    @classmethod
    def of(cls, airborne: bool, goal_reached: bool, landed: bool) -> Phase:
        """The phase of these facts (landed wins over in the air: a landing ends a flight)."""
        return cls((bool(airborne) and not landed, bool(goal_reached), bool(landed)))

    def with_(
        self,
        *,
        airborne: bool | None = None,
        goal_reached: bool | None = None,
        landed: bool | None = None,
    ) -> Phase:
        """This phase with one fact changed (not checked: assign it to a run to check)."""
        a, g, d = self.value
        return Phase.of(
            a if airborne is None else airborne,
            g if goal_reached is None else goal_reached,
            d if landed is None else landed,
        )

    def new_mission(self) -> Phase:
        """The phase a new mission (re-assignment) starts in: en route if in the air."""
        return Phase.EN_ROUTE if self.airborne else Phase.PENDING

    def check_move(self, new: Phase) -> None:
        """IllegalTransition unless ``new`` is this phase or a move of ``PHASE_MOVES``."""
        if new is not self and new not in PHASE_MOVES[self]:
            raise IllegalTransition(f"run phase {self.name} cannot become {new.name}")


PHASE_MOVES: dict[Phase, frozenset[Phase]] = {
    Phase.PENDING: frozenset({Phase.EN_ROUTE, Phase.REACHED_UNSEEN, Phase.LANDED_SHORT}),
    Phase.EN_ROUTE: frozenset({Phase.AT_GOAL, Phase.LANDED_SHORT}),
    Phase.AT_GOAL: frozenset({Phase.LANDED_AT_GOAL, Phase.EN_ROUTE}),
    Phase.REACHED_UNSEEN: frozenset({Phase.AT_GOAL, Phase.LANDED_AT_GOAL, Phase.PENDING}),
    Phase.LANDED_SHORT: frozenset({Phase.LANDED_AT_GOAL, Phase.PENDING}),
    Phase.LANDED_AT_GOAL: frozenset({Phase.PENDING}),
}
"""Phase -> the phases it may move to. Back to PENDING or EN_ROUTE only with a new
mission; LANDED_SHORT -> LANDED_AT_GOAL when a resume finds the goal was passed."""


class Standing(enum.Flag):
    """What the ground station holds against a vehicle (marks, combined)."""

    ACTIVE = 0
    CRASHED = enum.auto()
    LOST = enum.auto()
    """Declared lost: silent for longer than the timeout."""
    RETURNED = enum.auto()
    """Heard again after being lost."""
    HELD = enum.auto()
    """Held for good: flies to no goal, takes none, is landed at the end."""

    def with_(self, mark: Standing, on: bool) -> Standing:
        """This standing with ``mark`` added (or taken away: assign it to check)."""
        return self | mark if on else self & ~mark

    def check_move(self, new: Standing) -> None:
        """IllegalTransition unless ``new`` only adds marks, and RETURNED only after LOST."""
        if new & self != self:
            gone = self & ~new
            raise IllegalTransition(f"run standing cannot lose {gone.name}")
        if Standing.RETURNED in new and Standing.LOST not in new:
            raise IllegalTransition("a run is heard again only after it was lost")
