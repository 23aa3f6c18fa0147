"""The link port: what the flight core needs of a link to its vehicles, as a Protocol.

The core is given a link (:meth:`gcs.core.fleet.FleetCore.attach`) instead of building one,
so the same core flies real vehicles over MAVLink (:class:`gcs.link.fleet_link.FleetLink`)
and, in the fast tests, a fake fleet in memory. Every call names one vehicle by system id;
commands block until the vehicle accepts them and raise :class:`gcs.errors.CommandDenied`
(refused) or :class:`gcs.errors.LinkError` (no answer).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:  # types only: the port itself does no I/O
    from gcs.link.vehicle_state import VehicleSnapshot
    from gcs.mission.items import MissionItem
    from gcs.track import TrackSample


class LinkPort(Protocol):
    """A link to a fleet, as the flight core uses it."""

    # --- what the vehicles say --------------------------------------------------------------
    def sysids(self) -> list[int]:
        """System ids of the vehicles heard so far, sorted."""
        ...

    def snapshot(self, sysid: int) -> VehicleSnapshot:
        """The newest state of one vehicle (LinkError if never heard)."""
        ...

    def track_from(self, sysid: int, index: int) -> tuple[list[TrackSample], int]:
        """Track samples of one vehicle from ``index`` on, and the index after them."""
        ...

    def drain_statustexts(self, sysid: int) -> list[tuple[float, int, str]]:
        """(time, severity, text) of the STATUSTEXTs received since the last call."""
        ...

    def last_statustext(self, sysid: int) -> str | None:
        """The newest STATUSTEXT of one vehicle (None: none yet)."""
        ...

    def wait_for_vehicles(
        self, sysids: Sequence[int], timeout_s: float, *, poll: Callable[[], None] | None = None
    ) -> None:
        """Block until every system id was heard; LinkError naming the missing ones."""
        ...

    # --- what the ground station says -------------------------------------------------------
    def send_gcs_heartbeats(self) -> None:
        """One ground-station heartbeat to every vehicle heard (about 1 Hz)."""
        ...

    def arm(self, sysid: int) -> None:
        """Arm the vehicle."""
        ...

    def disarm(self, sysid: int) -> None:
        """Disarm the vehicle (on the ground)."""
        ...

    def start_mission(self, sysid: int) -> None:
        """Start the uploaded mission from item 0."""
        ...

    def set_mission_current(self, sysid: int, seq: int) -> None:
        """Go on from mission item ``seq`` (in flight, without landing)."""
        ...

    def hold(self, sysid: int) -> None:
        """Hold position (AUTO.LOITER)."""
        ...

    def resume_mission(self, sysid: int) -> None:
        """Back to AUTO.MISSION: go on from the current item (release of a hold)."""
        ...

    def land(self, sysid: int) -> None:
        """Land where the vehicle is."""
        ...

    def return_to_launch(self, sysid: int) -> None:
        """Return to the launch position and land."""
        ...

    def set_param(self, sysid: int, name: str, value: float) -> None:
        """Set a REAL32 parameter and wait until the vehicle echoes it."""
        ...

    def upload_mission(self, sysid: int, items: Sequence[MissionItem]) -> int:
        """Upload a mission; returns the retries it took (MissionRejected if refused)."""
        ...

    def download_mission(self, sysid: int) -> list[MissionItem]:
        """The mission the vehicle holds."""
        ...

    def close(self) -> None:
        """Close the link (idempotent)."""
        ...


VehicleCommand = Callable[[LinkPort, int], None]
"""An operator command to one vehicle, through the port."""

VEHICLE_COMMANDS: dict[str, VehicleCommand] = {
    "hold": lambda link, sysid: link.hold(sysid),
    "rtl": lambda link, sysid: link.return_to_launch(sysid),
    "land": lambda link, sysid: link.land(sysid),
}
"""The operator commands one vehicle can be sent (``FleetCore.command_vehicle``)."""
