"""The real link as the flight core's port (:class:`gcs.core.link_port.LinkPort`): a
:class:`Link` whose vehicles are commanded, uploaded to and read by system id.

It is a Link (the link layer's helpers in :mod:`gcs.link.commands`, :mod:`gcs.link.params`
and :mod:`gcs.link.mission_upload` take it as one); the methods here only name the
commands the core sends, so the core never builds MAVLink itself.
"""

from __future__ import annotations

from collections.abc import Sequence

from pymavlink import mavutil

from gcs.link import commands
from gcs.link.connection import Link
from gcs.link.mission_upload import download_mission, upload_mission
from gcs.link.params import set_param_real32
from gcs.mission.items import MissionItem
from gcs.track import TrackSample

MAV_CMD_DO_SET_MISSION_CURRENT = mavutil.mavlink.MAV_CMD_DO_SET_MISSION_CURRENT


class FleetLink(Link):
    """A MAVLink link to a fleet, with the commands the flight core sends."""

    def track_from(self, sysid: int, index: int) -> tuple[list[TrackSample], int]:
        """Track samples of one vehicle from ``index`` on, and the index after them."""
        return self.vehicle(sysid).track_from(index)

    def drain_statustexts(self, sysid: int) -> list[tuple[float, int, str]]:
        """(time, severity, text) of the STATUSTEXTs received since the last call."""
        return self.vehicle(sysid).drain_statustexts()

    def last_statustext(self, sysid: int) -> str | None:
        """The newest STATUSTEXT of one vehicle (None: none yet)."""
        return self.vehicle(sysid).last_statustext()

    def arm(self, sysid: int) -> None:
        """Arm the vehicle."""
        commands.arm(self, sysid)

    def disarm(self, sysid: int) -> None:
        """Disarm the vehicle."""
        commands.disarm(self, sysid)

    def start_mission(self, sysid: int) -> None:
        """MISSION_START from item 0 (AUTO.MISSION where the command is unsupported)."""
        commands.start_mission(self, sysid)

    def set_mission_current(self, sysid: int, seq: int) -> None:
        """MAV_CMD_DO_SET_MISSION_CURRENT: go on from item ``seq``."""
        commands.send_command(self, sysid, MAV_CMD_DO_SET_MISSION_CURRENT, (float(seq),))

    def hold(self, sysid: int) -> None:
        """AUTO.LOITER."""
        commands.hold(self, sysid)

    def resume_mission(self, sysid: int) -> None:
        """AUTO.MISSION: go on from the current item."""
        commands.set_px4_mode(self, sysid, commands.PX4_MAIN_AUTO, commands.PX4_AUTO_MISSION)

    def land(self, sysid: int) -> None:
        """MAV_CMD_NAV_LAND where the vehicle is."""
        commands.land(self, sysid)

    def return_to_launch(self, sysid: int) -> None:
        """MAV_CMD_NAV_RETURN_TO_LAUNCH."""
        commands.return_to_launch(self, sysid)

    def set_param(self, sysid: int, name: str, value: float) -> None:
        """PARAM_SET of a REAL32 parameter, waited for its echo."""
        set_param_real32(self, sysid, name, value)

    def upload_mission(self, sysid: int, items: Sequence[MissionItem]) -> int:
        """The mission protocol's upload; returns the retries it took."""
        return upload_mission(self, sysid, items)

    def download_mission(self, sysid: int) -> list[MissionItem]:
        """The mission protocol's download."""
        return list(download_mission(self, sysid))
