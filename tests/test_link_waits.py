"""The link's wait for vehicles ends at once when the link is closed from another thread
(the TUI quits while it connects), instead of running on to its timeout."""

from __future__ import annotations

import threading
import time

import pytest
from fly_support import DATA, free_udp_port

from gcs.errors import LinkError
from gcs.link import Link
from gcs.mission.spec import load_mission

WAIT_S = 5.0


def test_closing_the_link_ends_a_wait_for_vehicles() -> None:
    geo = load_mission(DATA / "fly_2v2g.toml").world.geo_origin
    with free_udp_port() as port:
        link = Link([f"udpin:127.0.0.1:{port}"], geo)
        closer = threading.Timer(0.3, link.close)
        closer.start()
        t0 = time.monotonic()
        with pytest.raises(LinkError, match="closed while waiting"):
            link.wait_for_vehicles([1, 2], WAIT_S)
        elapsed_s = time.monotonic() - t0
        closer.join()
    assert elapsed_s < WAIT_S / 2, elapsed_s
