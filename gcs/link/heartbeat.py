"""The ground station's own HEARTBEAT at 1 Hz from a thread of its own, whatever the flight
is busy with.

The vehicles' data-link-loss failsafe (PX4's COM_DL_LOSS_T, NAV_DLL_ACT; the embedded
simulator of ``gcs fly`` lands on it) counts only ground-station heartbeats. The fleet core
sends one per poll, but it does not poll while it blocks (an upload or a re-assignment over
a lossy link, a slow plan): this thread keeps the link alive meanwhile, as QGroundControl's
timer does. It sends nothing before the flight has a link.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable, Iterator
from typing import Any

PERIOD_S = 1.0


@contextlib.contextmanager
def gcs_heartbeats(link_of: Callable[[], Any], period_s: float = PERIOD_S) -> Iterator[None]:
    """Within the block, every ``period_s`` a GCS heartbeat to every vehicle of
    ``link_of()`` (a link with ``send_gcs_heartbeats()``, or None while there is none)."""
    stop = threading.Event()

    def loop() -> None:
        while not stop.wait(period_s):
            link = link_of()
            if link is None:
                continue
            with contextlib.suppress(Exception):  # a closed or failing link: the flight says so
                link.send_gcs_heartbeats()

    thread = threading.Thread(target=loop, daemon=True, name="gcs-heartbeat")
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(timeout=2.0)
