"""Watching one vehicle fly its mission: goal reached, landed, crashed, lost (no I/O here).

:class:`VehicleRun` is fed snapshots and new track samples by the fleet core and returns the
events they imply. Goal reached: the 3D distance to the goal is within the acceptance
radius while the vehicle flies to (or has just passed) the goal item, before it lands.

A run's state is two enums (:mod:`gcs.core.run_state`): its :class:`Phase` (pending, en
route, at the goal, landed ...; moves only along the table ``PHASE_MOVES``) and its
:class:`Standing` (crashed, lost, heard again, held: marks that are never taken back).
The booleans (``airborne``, ``landed``, ``lost``, ...) are views of them; setting one is a
transition, and an illegal one raises :class:`IllegalTransition`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from gcs.core import events as ev
from gcs.core.mission_build import VehicleMission, distance_to_go_m
from gcs.core.run_state import IllegalTransition, Phase, Standing
from gcs.mission.items import MAV_CMD_NAV_TAKEOFF
from gcs.mission.spec import Agent, Goal
from gcs.planning.plan_types import PathPlan
from gcs.track import TrackSample

if TYPE_CHECKING:  # a type only: the monitor does no I/O and needs no pymavlink
    from gcs.link.vehicle_state import VehicleSnapshot

AIRBORNE_STATES = ("IN_AIR", "TAKEOFF", "LANDING")
__all__ = ["AIRBORNE_STATES", "IllegalTransition", "Phase", "Standing", "VehicleRun", "silence_s"]


def silence_s(snap: VehicleSnapshot, now_s: float) -> float:
    """Seconds since the vehicle was last heard: any message counts, not only heartbeats,
    so a lossy link (1 Hz heartbeats, 30 % lost: three in a row 2.7 % of the time) does not
    declare a vehicle lost that still streams telemetry; inf before its first heartbeat."""
    if snap.heartbeats == 0:
        return math.inf
    return now_s - max(snap.last_heartbeat_s, snap.last_heard_s)


@dataclass
class VehicleRun:
    """One agent's vehicle through a flight."""

    agent: Agent
    sysid: int
    goal: Goal | None = None
    path: PathPlan | None = None
    mission: VehicleMission | None = None
    track_len: int = 0
    """Index of the next track sample to read (:meth:`VehicleState.track_from`)."""
    started_wall_s: float | None = None
    goal_distance_m: float = math.inf
    phase: Phase = Phase.PENDING
    """Where the vehicle is in its mission (set only along ``PHASE_MOVES``)."""
    standing: Standing = Standing.ACTIVE
    """Crashed, lost, heard again, held: marks only ever added."""
    mission_since_wall_s: float | None = None
    """When the current mission started (a re-assigned vehicle's new mission)."""
    history: list[tuple[str, VehicleMission]] = field(default_factory=list)
    """Earlier (goal, mission) pairs of this vehicle, replaced by re-assignment."""
    t_start_boot_s: float | None = None
    t_end_boot_s: float | None = None
    last_boot_s: float | None = None
    distance_to_go: float = math.inf
    events: list[ev.Event] = field(default_factory=list)
    crash_text: str | None = None
    """The vehicle's own word on its crash (its STATUSTEXT "Crash: ...", prefix dropped)."""
    crash_phase: str = ""
    """What it was doing when it crashed: "landing at T1", "flying to T1" or ""."""

    def __setattr__(self, name: str, value: object) -> None:
        """Every change of ``phase`` or ``standing`` is checked (IllegalTransition)."""
        if name == "phase" and "phase" in self.__dict__:
            self.phase.check_move(value)  # type: ignore[arg-type]
        elif name == "standing" and "standing" in self.__dict__:
            self.standing.check_move(value)  # type: ignore[arg-type]
        super().__setattr__(name, value)

    def restore_state(self, phase: Phase, standing: Standing) -> None:
        """Put back a recorded state (a checkpoint): not a transition, not checked."""
        object.__setattr__(self, "phase", phase)
        object.__setattr__(self, "standing", standing)

    # The booleans of the two enums; setting one is the transition it names.
    @property
    def airborne(self) -> bool:
        """Seen in the air on this mission and not landed since."""
        return self.phase.airborne

    @airborne.setter
    def airborne(self, value: bool) -> None:
        self.phase = self.phase.with_(airborne=value)

    @property
    def goal_reached(self) -> bool:
        """Its current goal was reached."""
        return self.phase.goal_reached

    @goal_reached.setter
    def goal_reached(self, value: bool) -> None:
        self.phase = self.phase.with_(goal_reached=value)

    @property
    def landed(self) -> bool:
        """Landed after flying its current mission."""
        return self.phase.landed

    @landed.setter
    def landed(self, value: bool) -> None:
        self.phase = self.phase.with_(landed=value)

    @property
    def crashed(self) -> bool:
        """Crashed (said so itself)."""
        return Standing.CRASHED in self.standing

    @crashed.setter
    def crashed(self, value: bool) -> None:
        self.standing = self.standing.with_(Standing.CRASHED, value)

    @property
    def lost(self) -> bool:
        """Declared lost (silent for longer than the timeout), even if heard again since."""
        return Standing.LOST in self.standing

    @lost.setter
    def lost(self, value: bool) -> None:
        self.standing = self.standing.with_(Standing.LOST, value)

    @property
    def returned(self) -> bool:
        """Heard again after being declared lost (held, never re-used)."""
        return Standing.RETURNED in self.standing

    @returned.setter
    def returned(self, value: bool) -> None:
        self.standing = self.standing.with_(Standing.RETURNED, value)

    @property
    def held(self) -> bool:
        """Held by the ground station (a returned vehicle, or one whose new mission could not
        be uploaded): flies to no goal, takes none, and is landed at the end of the flight."""
        return Standing.HELD in self.standing

    @held.setter
    def held(self, value: bool) -> None:
        self.standing = self.standing.with_(Standing.HELD, value)

    @property
    def assigned(self) -> bool:
        """True when the vehicle has a goal to fly to."""
        return self.mission is not None

    @property
    def finished(self) -> bool:
        """Done flying: landed (at its goal or not), crashed or lost."""
        return self.landed or self.crashed or self.lost

    def update(
        self,
        snap: VehicleSnapshot,
        samples: list[TrackSample],
        acceptance_m: float,
        heartbeat_timeout_s: float,
        now_s: float,
    ) -> list[ev.Event]:
        """Take new state and samples; return the events they cause."""
        out: list[ev.Event] = []
        if samples:
            self.last_boot_s = samples[-1].t_boot_s
        if self.started_wall_s is not None and self.mission is not None:
            self._watch_goal(samples, acceptance_m, out)
            self._watch_landing(snap, out)
            self.distance_to_go = (
                0.0
                if self.goal_reached
                else distance_to_go_m(self.mission, snap.p_world_m, snap.mission_seq)
            )
        if snap.crashed and not self.crashed:
            self.crashed = True
            self.crash_phase = self._phase(snap.mission_seq)
            out.append(ev.VehicleCrashed(agent=self.agent.id, sysid=self.sysid))
        silent_s = silence_s(snap, now_s)
        if silent_s > heartbeat_timeout_s and not self.lost:
            self.lost = True
            out.append(ev.VehicleLost(agent=self.agent.id, sysid=self.sysid, silent_s=silent_s))
        elif self.lost and not self.returned and silent_s <= heartbeat_timeout_s:
            self.returned = True
            out.append(ev.VehicleReturned(agent=self.agent.id, sysid=self.sysid))
        return out

    def note_statustext(self, text: str) -> None:
        """Keep the first crash STATUSTEXT ("Crash: ...") as the crash's reason."""
        if self.crash_text is None and text.lower().startswith("crash"):
            self.crash_text = text.split(":", 1)[1].strip() if ":" in text else text

    def _phase(self, seq: int) -> str:
        if self.mission is None or self.started_wall_s is None:
            return ""
        if seq >= self.mission.land_seq or self.goal_reached:
            return f"landing at {self.mission.goal}"
        items = self.mission.items
        if seq <= 0 and items and items[0].command == MAV_CMD_NAV_TAKEOFF:
            return f"taking off for {self.mission.goal}"
        return f"flying to {self.mission.goal}"

    def take_mission(
        self, goal: Goal, path: PathPlan | None, mission: VehicleMission, now_s: float
    ) -> None:
        """Fly a new mission (re-assignment): the old one goes to the history."""
        if self.mission is not None and self.goal is not None:
            self.history.append((self.goal.id, self.mission))
        self.goal, self.path, self.mission = goal, path, mission
        self.goal_distance_m = math.inf
        self.phase = self.phase.new_mission()
        if self.started_wall_s is None:
            self.started_wall_s = now_s
        self.mission_since_wall_s = now_s

    def stand_down(self) -> None:
        """No mission any more (a re-routing left it on its pad without goals): the old one
        goes to the history, and the flight no longer waits for it."""
        if self.mission is not None and self.goal is not None:
            self.history.append((self.goal.id, self.mission))
        self.goal, self.path, self.mission = None, None, None

    def _watch_goal(
        self, samples: list[TrackSample], acceptance_m: float, out: list[ev.Event]
    ) -> None:
        assert self.mission is not None and self.started_wall_s is not None
        since = max(self.started_wall_s, self.mission_since_wall_s or self.started_wall_s)
        for s in samples:
            if s.t_wall_s < since or s.mission_seq < self.mission.goal_seq:
                continue
            if self.landed:
                return
            d = math.dist(s.p_world_m, self.mission.goal_m)
            self.goal_distance_m = min(self.goal_distance_m, d)
            if d <= acceptance_m and not self.goal_reached:
                self.goal_reached = True
                out.append(
                    ev.GoalReached(agent=self.agent.id, goal=self.mission.goal, distance_m=d)
                )

    def _watch_landing(self, snap: VehicleSnapshot, out: list[ev.Event]) -> None:
        if not self.airborne and snap.armed and snap.landed_state in AIRBORNE_STATES:
            self.airborne = True
            if self.t_start_boot_s is None:
                self.t_start_boot_s = self.last_boot_s
        # at high --speed a whole flight can fall between two polls (the goal is still seen,
        # from the recorded track): a reached goal is proof enough that it flew
        flew = self.airborne or (self.goal_reached and not snap.armed)
        if flew and not self.landed and snap.on_ground:
            self.landed = True
            self.t_end_boot_s = self.last_boot_s
            out.append(ev.Landed(agent=self.agent.id, sysid=self.sysid))

    def progress(self, snap: VehicleSnapshot) -> ev.Progress:
        """A progress event for the operator."""
        return ev.Progress(
            agent=self.agent.id,
            sysid=self.sysid,
            mode=snap.mode,
            armed=snap.armed,
            landed_state=snap.landed_state,
            mission_seq=snap.mission_seq,
            distance_to_go_m=self.distance_to_go,
            p_world_m=snap.p_world_m,
        )

    @property
    def flight_time_s(self) -> float | None:
        """Vehicle time from take-off to landing (simulated seconds for sitl_sim)."""
        if self.t_start_boot_s is None:
            return None
        end = self.t_end_boot_s if self.t_end_boot_s is not None else self.last_boot_s
        return None if end is None else end - self.t_start_boot_s
