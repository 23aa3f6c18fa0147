"""Helpers for tests that read mission files with MAVSDK's mission_raw importers.

MAVSDK's plugins need a discovered system; the importers themselves only parse files. A
system appears when heartbeats reach MAVSDK: from a real sitl-sim vehicle, or (for pure
file tests) from a tiny pymavlink heartbeat sender.
"""

from __future__ import annotations

import asyncio
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2


@contextmanager
def heartbeat_sender(port: int, sysid: int = 1) -> Iterator[None]:
    """Send PX4 quadrotor heartbeats to 127.0.0.1:port at 5 Hz while the block runs."""
    stop = threading.Event()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mav = mavlink2.MAVLink(None, sysid, 1)

    def loop() -> None:
        while not stop.is_set():
            sock.sendto(mav.heartbeat_encode(2, 12, 1, 0, 3).pack(mav), ("127.0.0.1", port))
            mav.seq = (mav.seq + 1) % 256
            time.sleep(0.2)

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()
        sock.close()


def mavsdk_import(port: int, plans: list[Path], waypoints: list[Path]) -> dict[str, list[Any]]:
    """Import files with MAVSDK (listening on udpin port); returns items by file name."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync

    async def main() -> dict[str, list[Any]]:
        cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        sdk = Mavsdk(cfg)
        try:
            await sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
            system = await sdk.first_autopilot(15.0)
            assert system is not None, "MAVSDK saw no vehicle"
            raw = MissionRawAsync(system)
            out: dict[str, list[Any]] = {}
            for p in plans:
                out[p.name] = list((await raw.import_qgroundcontrol_mission(str(p))).mission_items)
            for p in waypoints:
                data = await raw.import_mission_planner_mission(str(p))
                out[p.name] = list(data.mission_items)
            return out
        finally:
            sdk.destroy()

    return asyncio.run(main())
