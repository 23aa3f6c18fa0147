"""Typed events of the ground-station core, and the bus that delivers them.

The core emits; ``gcs fly`` prints them, the run folder journals them (JSON lines) and the
TUI turns them into Textual messages. Callbacks run in the emitting thread and must be quick
and thread-safe.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

from gcs.core.outcome import Outcome

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Event:
    """Base of every core event."""

    kind: ClassVar[str] = "event"
    t_unix_s: float = field(default_factory=time.time, kw_only=True)
    """Wall-clock time of the event, seconds since the Unix epoch."""

    def to_json(self) -> dict[str, Any]:
        """One journal line: {"t": ..., "event": kind, fields...}."""
        data = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        data.pop("t_unix_s")
        return {"t": round(self.t_unix_s, 6), "event": self.kind, **data}


@dataclass(frozen=True)
class Info(Event):
    """A progress message for the operator (simulator output, a stage starting)."""

    kind: ClassVar[str] = "info"
    message: str


@dataclass(frozen=True)
class Alert(Event):
    """Something went wrong but the flight goes on."""

    kind: ClassVar[str] = "warning"
    message: str


@dataclass(frozen=True)
class VehiclesConnected(Event):
    """Every expected vehicle sent a heartbeat."""

    kind: ClassVar[str] = "vehicles_connected"
    sysid_of: dict[str, int]
    """Agent id -> system id."""


@dataclass(frozen=True)
class PlanReady(Event):
    """Planning and assignment are done."""

    kind: ClassVar[str] = "plan_ready"
    assignment: dict[str, str]
    """Agent id -> goal id."""
    total_cost: float
    unserved_goals: tuple[str, ...]
    unassigned_agents: tuple[str, ...]
    unreachable_goals: tuple[str, ...]


@dataclass(frozen=True)
class MissionUploaded(Event):
    """A vehicle accepted its mission."""

    kind: ClassVar[str] = "mission_uploaded"
    agent: str
    sysid: int
    items: int
    retries: int


@dataclass(frozen=True)
class CommandResult(Event):
    """Result of an operator action on one vehicle."""

    kind: ClassVar[str] = "command_result"
    action: str
    agent: str
    sysid: int
    ok: bool
    message: str = ""


@dataclass(frozen=True)
class Progress(Event):
    """Periodic state of one vehicle in flight."""

    kind: ClassVar[str] = "progress"
    agent: str
    sysid: int
    mode: str
    armed: bool
    landed_state: str
    mission_seq: int
    distance_to_go_m: float
    p_world_m: Vec3 | None


@dataclass(frozen=True)
class GoalReached(Event):
    """A vehicle came within the acceptance radius of its goal."""

    kind: ClassVar[str] = "goal_reached"
    agent: str
    goal: str
    distance_m: float


@dataclass(frozen=True)
class RoutesReady(Event):
    """A routes mission is planned: every vehicle's goals in the order it serves them."""

    kind: ClassVar[str] = "routes_ready"
    routes: dict[str, tuple[str, ...]]
    """Agent id -> its goals in order (vehicles without a route are left out)."""
    makespan_s: float
    """Planned end of the last route, s after go."""
    unserved_goals: tuple[str, ...]


@dataclass(frozen=True)
class GoalServed(Event):
    """A vehicle flying a route finished its hold (wait and service) at one of its goals."""

    kind: ClassVar[str] = "goal_served"
    agent: str
    goal: str
    t_served_s: float
    """Vehicle time since go, s."""
    distance_m: float
    """Closest approach to the goal while flying to it, m."""


@dataclass(frozen=True)
class Rerouted(Event):
    """The unserved goals of a routes mission were routed again after a loss."""

    kind: ClassVar[str] = "rerouted"
    reason: str
    routes: dict[str, tuple[str, ...]]
    """Agent id -> its new route's goals in order."""
    unserved_goals: tuple[str, ...]
    """Goals the new routes leave unserved."""


@dataclass(frozen=True)
class Landed(Event):
    """A vehicle is on the ground and disarmed after flying."""

    kind: ClassVar[str] = "landed"
    agent: str
    sysid: int


@dataclass(frozen=True)
class StatusText(Event):
    """A STATUSTEXT from a vehicle."""

    kind: ClassVar[str] = "statustext"
    sysid: int
    severity: int
    text: str


@dataclass(frozen=True)
class VehicleCrashed(Event):
    """A vehicle reports MAV_STATE_EMERGENCY (a crash)."""

    kind: ClassVar[str] = "vehicle_crashed"
    agent: str
    sysid: int


@dataclass(frozen=True)
class VehicleLost(Event):
    """A vehicle stopped sending heartbeats."""

    kind: ClassVar[str] = "vehicle_lost"
    agent: str
    sysid: int
    silent_s: float


@dataclass(frozen=True)
class VehicleReturned(Event):
    """A vehicle declared lost is heard again: it is held, not re-used."""

    kind: ClassVar[str] = "vehicle_returned"
    agent: str
    sysid: int


@dataclass(frozen=True)
class Reassigned(Event):
    """The goals not yet reached were assigned again (a vehicle lost, crashed or freed)."""

    kind: ClassVar[str] = "reassigned"
    reason: str
    t_sim_s: float | None
    """Vehicle (simulated) time of the newest position received, seconds."""
    old_assignment: dict[str, str]
    new_assignment: dict[str, str]
    costs: dict[str, float]
    """Planned cost of each new (agent, goal) pair."""
    total_cost: float
    unserved_goals: tuple[str, ...]
    plan_s: float
    """Wall time the re-planning took, seconds."""
    uploaded: dict[str, bool] = field(default_factory=dict)
    """Agent -> whether its new mission was uploaded and started."""
    failed: dict[str, str] = field(default_factory=dict)
    """Agent -> "goal: error" of the new missions that failed (those vehicles are held)."""


@dataclass(frozen=True)
class SeparationWarning(Event):
    """Two vehicles' centres came closer than ``[flight] separation_m`` (live telemetry)."""

    kind: ClassVar[str] = "separation_warning"
    agents: tuple[str, str]
    distance_m: float
    """Centre-to-centre distance, metres."""
    body_gap_m: float
    """Distance between the two bodies' surfaces (centre distance - 2 body radii), metres."""
    separation_m: float
    p_world_m: Vec3
    """Midpoint of the two centres, world metres."""


@dataclass(frozen=True)
class SeparationHold(Event):
    """The separation watch held a vehicle (AUTO.LOITER) to let another pass."""

    kind: ClassVar[str] = "separation_hold"
    agent: str
    sysid: int
    yields_to: str
    distance_m: float
    """Centre distance when held, metres."""
    predicted_min_m: float
    """Closest approach predicted without the hold (constant velocity), metres."""
    in_s: float
    """Time to that closest approach, s."""
    ok: bool = True
    """False: the hold was refused or not answered (message says why)."""
    message: str = ""


@dataclass(frozen=True)
class SeparationRelease(Event):
    """A vehicle held by the separation watch goes on with its mission (AUTO.MISSION)."""

    kind: ClassVar[str] = "separation_release"
    agent: str
    sysid: int
    held_s: float
    ok: bool = True
    message: str = ""


@dataclass(frozen=True)
class SeparationStalemate(Event):
    """A vehicle held by the separation watch is still blocked by one standing still in its
    way: the watch gives it up and the core holds it for good (landed at the end)."""

    kind: ClassVar[str] = "separation_stalemate"
    agent: str
    sysid: int
    blocked_by: str
    held_s: float


@dataclass(frozen=True)
class FlightEnded(Event):
    """The flight is over."""

    kind: ClassVar[str] = "flight_ended"
    success: bool
    """True only for the outcome "success" (every vehicle accounted for)."""
    reason: str
    outcome: Outcome = Outcome.FAILED
    """Success, goals served with losses, or failed (journaled as its value)."""


Listener = Callable[[Event], None]


class EventBus:
    """Delivers events to every subscribed listener, in order, from any thread."""

    def __init__(self) -> None:
        self._listeners: list[Listener] = []
        self._lock = threading.RLock()

    def subscribe(self, listener: Listener) -> None:
        """Add a listener."""
        with self._lock:
            self._listeners.append(listener)

    def unsubscribe(self, listener: Listener) -> None:
        """Remove a listener."""
        with self._lock:
            self._listeners.remove(listener)

    def emit(self, event: Event) -> None:
        """Deliver one event to every listener."""
        with self._lock:
            listeners = list(self._listeners)
            for listener in listeners:
                listener(event)


def separation_line(event: SeparationWarning | SeparationHold | SeparationRelease) -> str:
    """The line of a separation-watch event (``gcs fly`` and the TUI's event log)."""
    if isinstance(event, SeparationWarning):
        a, b = event.agents
        return (
            f"SEPARATION {a}-{b}: {event.distance_m:.2f} m between centres "
            f"({event.body_gap_m:.2f} m between bodies) < {event.separation_m:g} m"
        )
    failed = "" if event.ok else f" FAILED: {event.message}"
    if isinstance(event, SeparationHold):
        return (
            f"{event.agent}: held to let {event.yields_to} pass (predicted "
            f"{event.predicted_min_m:.2f} m in {event.in_s:.1f} s){failed}"
        )
    return f"{event.agent}: released after {event.held_s:.1f} s, mission goes on{failed}"
