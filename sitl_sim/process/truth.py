"""Ground truth of a running simulator, published over loopback UDP for test fixtures.

A client's MAVLink view of a vehicle is what the vehicle reports, through a link that may
drop packets; tests also need the simulator's own state. When the environment variable
``SITL_SIM_TRUTH_PORT`` is set (``sitl_sim.Fleet`` sets it), every worker sends one JSON
datagram to 127.0.0.1:<port> about ``PUBLISH_HZ`` times per wall second::

    {"v": 1, "worker": 0, "t_s": 12.3,
     "vehicles": [{"sysid": 1, "position_world_m": [x, y, z],
                   "velocity_world_mps": [vx, vy, vz], "armed": true,
                   "mode": "AUTO.MISSION", "crashed": false, "in_air": true,
                   "crash_reason": null, "collided_with_sysid": null}]}

World frame: x east, y north, z up, metres; ``t_s`` is simulated time. Without the variable
nothing is sent. ``crash_reason`` says what a crashed vehicle hit ("body touched occupied
voxel [3, 1, 2]", "collision with vehicle 1 (sysid 2)"); ``collided_with_sysid`` names the
other vehicle of a collision. :class:`TruthListener` is the receiving end (a thread keeping
the latest state of every vehicle).
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

ENV_PORT = "SITL_SIM_TRUTH_PORT"
"""Environment variable naming the loopback UDP port truth is sent to."""
PUBLISH_HZ = 10.0
"""Truth datagrams per wall second and worker."""
HOST = "127.0.0.1"
FORMAT_VERSION = 1


# -- simulator side -------------------------------------------------------------------------
class TruthPublisher:
    """Sends a worker's vehicle states (used by ``sitl_sim.process.runner.worker_main``)."""

    def __init__(self, port: int, worker_id: int) -> None:
        self.address = (HOST, port)
        self.worker_id = worker_id
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._next_wall = 0.0

    @classmethod
    def from_env(cls, worker_id: int) -> TruthPublisher | None:
        """A publisher if ``SITL_SIM_TRUTH_PORT`` names a port, else None."""
        text = os.environ.get(ENV_PORT, "")
        if not text.isdigit() or not 1 <= int(text) <= 65535:
            return None
        return cls(int(text), worker_id)

    def publish(self, sim_time_s: float, vehicles: Sequence[Any], force: bool = False) -> None:
        """Send the states of ``vehicles`` (``sitl_sim.mavlink.vehicle.Vehicle``) if one is due."""
        now = time.monotonic()
        if now < self._next_wall and not force:
            return
        self._next_wall = now + 1.0 / PUBLISH_HZ
        body = {
            "v": FORMAT_VERSION,
            "worker": self.worker_id,
            "t_s": round(sim_time_s, 4),
            "vehicles": [_vehicle_state(v) for v in vehicles],
        }
        with contextlib.suppress(OSError):  # nobody listening: truth is best effort
            self.sock.sendto(json.dumps(body).encode(), self.address)

    def close(self) -> None:
        """Release the socket."""
        self.sock.close()


def _vehicle_state(v: Any) -> dict[str, Any]:
    ap = v.autopilot
    return {
        "sysid": int(v.sysid),
        "position_world_m": [round(float(c), 4) for c in v.x[0:3]],
        "velocity_world_mps": [round(float(c), 4) for c in v.x[3:6]],
        "armed": bool(ap.armed),
        "mode": str(ap.mode.label),
        "crashed": bool(ap.crashed),
        "in_air": bool(ap.in_air),
        "crash_reason": v.crash_reason,
        "collided_with_sysid": v.collided_with_sysid,
    }


# -- fixture side ---------------------------------------------------------------------------
@dataclass(frozen=True)
class VehicleTruth:
    """One vehicle's simulated state at simulated time ``t_s`` (read-only)."""

    sysid: int
    t_s: float
    position_world_m: tuple[float, float, float]
    """Position, world frame (x east, y north, z up), m."""
    velocity_world_mps: tuple[float, float, float]
    """Velocity, world frame, m/s."""
    armed: bool
    mode: str
    """PX4 mode name, e.g. "AUTO.MISSION"."""
    crashed: bool
    in_air: bool
    received_wall_s: float
    """time.monotonic() when this state arrived."""
    crash_reason: str | None = None
    """What the vehicle crashed on, e.g. "collision with vehicle 1 (sysid 2)" (None: no crash)."""
    collided_with_sysid: int | None = None
    """System id of the vehicle it collided with (None: no collision)."""

    @property
    def position_ned_m(self) -> tuple[float, float, float]:
        """Position in the vehicle's local NED frame (as LOCAL_POSITION_NED reports it), m."""
        return _to_ned(self.position_world_m)

    @property
    def velocity_ned_mps(self) -> tuple[float, float, float]:
        """Velocity, local NED frame, m/s."""
        return _to_ned(self.velocity_world_mps)


def _to_ned(p: tuple[float, float, float]) -> tuple[float, float, float]:
    import numpy as np

    from gcs.frames import world_to_ned

    ned = world_to_ned(np.array(p, dtype=np.float64))
    return (float(ned[0]), float(ned[1]), float(ned[2]))


def parse_datagram(data: bytes, received_wall_s: float) -> list[VehicleTruth]:
    """The vehicle states of one truth datagram (empty if it is not one)."""
    try:
        body = json.loads(data)
        if body.get("v") != FORMAT_VERSION:
            return []
        t_s = float(body["t_s"])
        return [
            VehicleTruth(
                sysid=int(s["sysid"]),
                t_s=t_s,
                position_world_m=_triple(s["position_world_m"]),
                velocity_world_mps=_triple(s["velocity_world_mps"]),
                armed=bool(s["armed"]),
                mode=str(s["mode"]),
                crashed=bool(s["crashed"]),
                in_air=bool(s["in_air"]),
                received_wall_s=received_wall_s,
                crash_reason=_optional_str(s.get("crash_reason")),
                collided_with_sysid=_optional_int(s.get("collided_with_sysid")),
            )
            for s in body["vehicles"]
        ]
    except (ValueError, KeyError, TypeError, IndexError, AttributeError):
        return []


def _optional_str(value: Any) -> str | None:
    return None if value is None else str(value)


def _optional_int(value: Any) -> int | None:
    return None if value is None else int(value)


def _triple(values: Any) -> tuple[float, float, float]:
    return (float(values[0]), float(values[1]), float(values[2]))


class TruthListener:
    """Receives truth datagrams on an OS-chosen loopback port in a daemon thread."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((HOST, 0))
        self.sock.settimeout(0.2)
        self.port: int = self.sock.getsockname()[1]
        self._latest: dict[int, VehicleTruth] = {}
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name="sitl-sim-truth")
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65535)
            except TimeoutError:
                continue
            except OSError:
                return
            states = parse_datagram(data, time.monotonic())
            with self._changed:
                for s in states:
                    self._latest[s.sysid] = s
                self._changed.notify_all()

    def latest(self, sysid: int) -> VehicleTruth | None:
        """The newest state of vehicle ``sysid`` (None before the first datagram)."""
        with self._lock:
            return self._latest.get(sysid)

    def wait_newer(self, sysid: int, after_wall_s: float, timeout_s: float) -> VehicleTruth:
        """The first state of ``sysid`` received after ``after_wall_s`` (TimeoutError)."""
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while True:
                s = self._latest.get(sysid)
                if s is not None and s.received_wall_s > after_wall_s:
                    return s
                left = deadline - time.monotonic()
                if left <= 0.0:
                    raise TimeoutError(f"no ground truth from vehicle {sysid}")
                self._changed.wait(left)

    def close(self) -> None:
        """Stop the thread and release the port (idempotent)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)
        self.sock.close()
