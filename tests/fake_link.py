"""A fake fleet behind the flight core's link port (:class:`gcs.core.link_port.LinkPort`),
in memory, for the fast tests: no sockets, no simulator, no MAVLink.

Each vehicle flies its uploaded mission one item per :meth:`FakeLink.step` (the test adds
``step`` to the core's ``poll_checks``, so one poll is one step): it jumps to the item's
target, records a track sample there, takes off at the first position item and lands (on
its home height) at the NAV_LAND item, then disarms. NAV_DELAY and DO_CHANGE_SPEED items
pass at once. AUTO.LOITER stops it where it is, AUTO.LAND and RTL land it within one step.
A test breaks it on purpose: :meth:`silence` (no message: lost, commands unanswered),
:meth:`speak` (heard again), :meth:`crash`, ``refuse_uploads`` (MissionRejected),
``deny`` (a command name -> MAV_RESULT name it is denied with). Everything sent is in
``sent`` as (system id, what).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink2

from gcs.core.mission_build import mission_from_items
from gcs.errors import CommandDenied, LinkError, MissionRejected
from gcs.frames import GeoOrigin
from gcs.link.vehicle_state import VehicleSnapshot
from gcs.mission.items import (
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MissionItem,
)
from gcs.track import TrackSample

Vec3 = tuple[float, float, float]
BOOT_STEP_S = 0.1
"""Vehicle time one step takes, s."""
_MOVES = (MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LAND)


@dataclass
class FakeVehicle:
    """One fake vehicle."""

    sysid: int
    home_m: Vec3
    p_m: Vec3
    mode: str = "AUTO.LOITER"
    armed: bool = False
    in_air: bool = False
    crashed: bool = False
    silent: bool = False
    items: tuple[MissionItem, ...] = ()
    route_m: tuple[Vec3, ...] = ()
    seq: int = -1
    boot_s: float = 0.0
    last_heard_s: float = field(default_factory=time.monotonic)
    track: list[TrackSample] = field(default_factory=list)
    texts: list[tuple[float, int, str]] = field(default_factory=list)

    def snapshot(self) -> VehicleSnapshot:
        """What the link would say of this vehicle now."""
        return VehicleSnapshot(
            sysid=self.sysid, mode=self.mode, armed=self.armed, crashed=self.crashed,
            landed_state="IN_AIR" if self.in_air else "ON_GROUND", p_world_m=self.p_m,
            v_world_mps=(0.0, 0.0, 0.0), mission_seq=self.seq, mission_total=len(self.items),
            heartbeats=1, last_heard_s=self.last_heard_s, last_heartbeat_s=self.last_heard_s,
        )  # fmt: skip

    def step(self, now_s: float) -> None:
        """One item further (in AUTO.MISSION), or land (AUTO.LAND / AUTO.RTL)."""
        if self.crashed or self.silent:
            return
        self.last_heard_s = now_s
        self.boot_s += BOOT_STEP_S
        if self.mode in ("AUTO.LAND", "AUTO.RTL") and (self.in_air or self.armed):
            x, y = (self.home_m[0], self.home_m[1]) if self.mode == "AUTO.RTL" else self.p_m[:2]
            self._touch_down((x, y, self.home_m[2]))
        elif self.mode == "AUTO.MISSION" and self.armed and 0 <= self.seq < len(self.items):
            item = self.items[self.seq]
            if item.command == MAV_CMD_NAV_LAND:
                goal = self.route_m[self.seq]
                self._touch_down((goal[0], goal[1], self.home_m[2]))
                return
            if item.command in _MOVES:
                self.p_m, self.in_air = self.route_m[self.seq], True
            self._sample()
            self.seq = min(self.seq + 1, len(self.items) - 1)
        else:
            self._sample()

    def _touch_down(self, p_m: Vec3) -> None:
        self.p_m, self.in_air, self.armed = p_m, False, False
        self._sample()

    def _sample(self) -> None:
        self.track.append(TrackSample(time.monotonic(), self.boot_s, self.p_m, self.seq))


class FakeLink:
    """A fleet of fake vehicles, spoken to through the link port."""

    def __init__(self, geo: GeoOrigin, homes_m: dict[int, Vec3]) -> None:
        """``homes_m``: system id -> launch pad of each vehicle (heard from the start)."""
        self.geo = geo
        self.vehicles = {s: FakeVehicle(s, p, p) for s, p in homes_m.items()}
        self.sent: list[tuple[int, str]] = []
        self.refuse_uploads: set[int] = set()
        self.deny: dict[str, str] = {}
        """Command name ("arm", "hold", ...) -> the MAV_RESULT name it is denied with."""
        self.closed = False

    # --- what the test does -----------------------------------------------------------------
    def step(self) -> None:
        """Every vehicle one step further."""
        now = time.monotonic()
        for v in self.vehicles.values():
            v.step(now)

    def silence(self, sysid: int) -> None:
        """The vehicle says nothing more (and answers nothing) until :meth:`speak`."""
        v = self.vehicles[sysid]
        v.silent, v.last_heard_s = True, time.monotonic() - 1e3

    def speak(self, sysid: int) -> None:
        """The vehicle is heard again."""
        v = self.vehicles[sysid]
        v.silent, v.last_heard_s = False, time.monotonic()

    def crash(self, sysid: int, why: str = "body touched occupied voxel") -> None:
        """The vehicle crashes where it is (and says so)."""
        v = self.vehicles[sysid]
        v.crashed, v.armed, v.in_air = True, False, False
        v.texts.append((time.monotonic(), 2, f"Crash: {why}"))

    # --- the port ---------------------------------------------------------------------------
    def sysids(self) -> list[int]:
        return sorted(self.vehicles)

    def snapshot(self, sysid: int) -> VehicleSnapshot:
        if sysid not in self.vehicles:
            raise LinkError(f"no vehicle with system id {sysid} on the link")
        return self.vehicles[sysid].snapshot()

    def track_from(self, sysid: int, index: int) -> tuple[list[TrackSample], int]:
        track = self.vehicles[sysid].track
        return list(track[index:]), len(track)

    def drain_statustexts(self, sysid: int) -> list[tuple[float, int, str]]:
        v = self.vehicles[sysid]
        out, v.texts = v.texts, []
        return out

    def last_statustext(self, sysid: int) -> str | None:
        return None

    def wait_for_vehicles(
        self, sysids: Sequence[int], timeout_s: float, *, poll: Callable[[], None] | None = None
    ) -> None:
        missing = [s for s in sysids if s not in self.vehicles]
        if missing:
            raise LinkError(f"no heartbeat from system id(s) {missing}")

    def send_gcs_heartbeats(self) -> None:
        pass

    def _answer(self, sysid: int, what: str) -> FakeVehicle:
        """The vehicle, if it answers ``what`` (LinkError: silent; CommandDenied: denied)."""
        self.sent.append((sysid, what))
        v = self.vehicles[sysid]
        if v.silent:
            raise LinkError(f"system id {sysid} did not answer {what}")
        if what in self.deny:
            name = self.deny[what]
            raise CommandDenied(f"system id {sysid} denied {what}: {name}", getattr(mavlink2, name))
        return v

    def arm(self, sysid: int) -> None:
        self._answer(sysid, "arm").armed = True

    def disarm(self, sysid: int) -> None:
        self._answer(sysid, "disarm").armed = False

    def start_mission(self, sysid: int) -> None:
        v = self._answer(sysid, "start")
        v.mode, v.seq = "AUTO.MISSION", 0

    def set_mission_current(self, sysid: int, seq: int) -> None:
        self._answer(sysid, "set_current").seq = seq

    def hold(self, sysid: int) -> None:
        self._answer(sysid, "hold").mode = "AUTO.LOITER"

    def resume_mission(self, sysid: int) -> None:
        self._answer(sysid, "resume").mode = "AUTO.MISSION"

    def land(self, sysid: int) -> None:
        self._answer(sysid, "land").mode = "AUTO.LAND"

    def return_to_launch(self, sysid: int) -> None:
        self._answer(sysid, "rtl").mode = "AUTO.RTL"

    def set_param(self, sysid: int, name: str, value: float) -> None:
        self._answer(sysid, f"param {name}")

    def upload_mission(self, sysid: int, items: Sequence[MissionItem]) -> int:
        v = self._answer(sysid, "upload")
        if sysid in self.refuse_uploads:
            raise MissionRejected(f"system id {sysid} rejected the mission: MAV_MISSION_DENIED")
        m = mission_from_items("fake", "fake", tuple(items), self.geo, v.home_m[2])
        v.items, v.route_m, v.seq = tuple(items), m.route_m, 0
        return 0

    def download_mission(self, sysid: int) -> list[MissionItem]:
        return list(self._answer(sysid, "download").items)

    def close(self) -> None:
        self.closed = True
