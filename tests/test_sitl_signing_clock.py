"""A signed sitl-sim vehicle cannot be locked out (issue 16): a packet on the ground
station's own signing stream stamped a year ahead (with the right key, or with a wrong key,
which pymavlink's check stored before verifying) is refused, the vehicle's own timestamps
stay on the clock, and the ground station's link keeps commanding it."""

from __future__ import annotations

import contextlib
import time
from pathlib import Path

import pytest
from fly_support import tlog_messages, wait_for
from forge_support import YEAR_S, encoder
from mav_raw_client import RawClient

from gcs.frames import GeoOrigin
from gcs.link import Link
from gcs.link.connection import GCS_COMPONENT_ID, GCS_SYSTEM_ID, link_id_of
from gcs.link.mission_upload import download_mission
from gcs.signing.check import MAX_FUTURE_S, packet_timestamp, signing_timestamp
from gcs.signing.key import load_signing_key
from sitl_sim import Fleet

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

CMD_REQUEST_MESSAGE, MSG_HOME_POSITION = 512, 242
WRONG_KEY = bytes(range(32))


def test_a_packet_stamped_a_year_ahead_locks_no_one_out(tmp_path: Path) -> None:
    key_file = tmp_path / "fleet.key"
    key_file.write_text("clock-test-passphrase\n")
    key = load_signing_key(key_file)
    with (
        Fleet(vehicles=1, speed=1, allow_failure_injection=False, log_dir=tmp_path / "sim",
              wait_armable=False, extra_args=["--signing-key-file", str(key_file)]) as fleet,
        Link([fleet.vehicles[0].pymavlink_url], GeoOrigin(*fleet.vehicles[0].origin_lla),
             signing_key=key) as link,
        contextlib.closing(RawClient(src_system=GCS_SYSTEM_ID)) as forger,
    ):  # fmt: skip
        link.wait_for_vehicles([1], 60.0)
        assert download_mission(link, 1) == []
        port = fleet.vehicles[0].listen_port
        ahead = time.time() + YEAR_S
        # the ground station's own stream (link id, 255, 190), a year ahead
        for secret in (WRONG_KEY, key.secret):
            forger.mav = encoder(GCS_SYSTEM_ID, GCS_COMPONENT_ID, key=secret, t_unix_s=ahead,
                                 link_id=link_id_of(1))  # fmt: skip
            since = time.monotonic()
            forger.command(port, 1, CMD_REQUEST_MESSAGE, MSG_HOME_POSITION)
            assert forger.wait_for(lambda m: m.get_type() == "COMMAND_ACK", 1.0, since) is None
        assert download_mission(link, 1) == []  # the link still commands the vehicle
        seen = link.snapshot(1).heartbeats
        wait_for(lambda: link.snapshot(1).heartbeats >= seen + 2, 15.0, "heartbeats go on")
        limit = signing_timestamp(time.time() + MAX_FUTURE_S)
    sent = [m for m in tlog_messages(fleet.vehicles[0].tlog_path) if m.get_srcSystem() == 1]
    stamps = [packet_timestamp(bytes(m.get_msgbuf())) for m in sent]
    assert stamps and max(stamps) < limit  # the vehicle's own clock never jumped a year ahead
