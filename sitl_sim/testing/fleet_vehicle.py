"""One vehicle of a :class:`sitl_sim.Fleet`: its ids, the URLs a client uses, ground truth."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path

from sitl_sim.errors import SimError
from sitl_sim.process.truth import TruthListener, VehicleTruth

HOST = "127.0.0.1"


class FleetVehicle:
    """A simulated vehicle (read-only view; the simulator owns the state).

    Connection: ``connection_url`` (MAVSDK form, ``udpin://127.0.0.1:PORT``) and
    ``pymavlink_url`` (``udpin:127.0.0.1:PORT``) listen on the vehicle's own API port
    14540 + K + i, like a client of PX4 SITL instance i; ``gcs_url`` / ``gcs_pymavlink_url``
    listen on the ground-station port 14550 + K, which every vehicle of the fleet sends to.
    Ground truth (``truth()``, ``position_world_m``, ``armed``...) comes from the simulator
    itself over a side channel, never from the MAVLink stream a client sees.
    """

    def __init__(
        self,
        index: int,
        sysid: int,
        start_m: tuple[float, float, float],
        ports: tuple[int, int, int],
        log_dir: Path,
        truth: TruthListener,
        origin_lla: tuple[float, float, float],
    ) -> None:
        self.index = index
        """Position in the fleet (from 0), PX4 SITL's instance number."""
        self.sysid = sysid
        """MAVLink system id (component 1)."""
        self.start_m = start_m
        """Start position, world frame (x east, y north, z up), m."""
        self.api_port, self.listen_port, self.gcs_port = ports
        self.log_path = log_dir / f"vehicle-{sysid}.log"
        """The vehicle's JSON-lines run log (events: arming, mission, crash...)."""
        self.tlog_path = log_dir / f"vehicle-{sysid}.tlog"
        """Every MAVLink packet the vehicle sent and received (pymavlink reads it)."""
        self.origin_lla = origin_lla
        """Geodetic position of the world origin (lat_deg, lon_deg, alt_amsl_m)."""
        self._truth = truth

    def __repr__(self) -> str:
        return f"FleetVehicle(sysid={self.sysid}, url={self.connection_url!r})"

    # -- URLs ------------------------------------------------------------------------------
    @property
    def connection_url(self) -> str:
        """MAVSDK URL of this vehicle's API link: ``udpin://127.0.0.1:<14540 + K + i>``."""
        return f"udpin://{HOST}:{self.api_port}"

    @property
    def pymavlink_url(self) -> str:
        """pymavlink (``mavutil.mavlink_connection``) URL of the same link."""
        return f"udpin:{HOST}:{self.api_port}"

    @property
    def gcs_url(self) -> str:
        """MAVSDK URL of the ground-station port every vehicle sends to (14550 + K)."""
        return f"udpin://{HOST}:{self.gcs_port}"

    @property
    def gcs_pymavlink_url(self) -> str:
        """pymavlink URL of the ground-station port."""
        return f"udpin:{HOST}:{self.gcs_port}"

    @property
    def udpout_url(self) -> str:
        """pymavlink URL that sends straight to the port the vehicle listens on."""
        return f"udpout:{HOST}:{self.listen_port}"

    def global_at(self, p_world_m: Sequence[float]) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_amsl_m) of a world point (x east, y north, z up, m), with
        PX4's map projection: what to put in a mission item."""
        import numpy as np

        from gcs.frames import GeoOrigin

        return GeoOrigin(*self.origin_lla).world_to_global(np.asarray(p_world_m, dtype=float))

    # -- ground truth ----------------------------------------------------------------------
    def truth(self) -> VehicleTruth:
        """The newest simulated state (raises SimError if the simulator sent none)."""
        state = self._truth.latest(self.sysid)
        if state is None:
            raise SimError(f"no ground truth from vehicle {self.sysid} yet")
        return state

    def fresh_truth(self, timeout_s: float = 2.0) -> VehicleTruth:
        """A state received after this call (waits for the next 10 Hz update)."""
        try:
            return self._truth.wait_newer(self.sysid, time.monotonic(), timeout_s)
        except TimeoutError:
            raise SimError(f"no ground truth from vehicle {self.sysid} for {timeout_s} s") from None

    @property
    def position_world_m(self) -> tuple[float, float, float]:
        """Position, world frame (x east, y north, z up), m."""
        return self.truth().position_world_m

    @property
    def position_ned_m(self) -> tuple[float, float, float]:
        """Position, local NED frame (what LOCAL_POSITION_NED reports without noise), m."""
        return self.truth().position_ned_m

    @property
    def armed(self) -> bool:
        """True while the motors are armed."""
        return self.truth().armed

    @property
    def mode(self) -> str:
        """PX4 flight mode name ("AUTO.LOITER", "AUTO.MISSION", "OFFBOARD"...)."""
        return self.truth().mode

    @property
    def crashed(self) -> bool:
        """True once the vehicle touched an obstacle or another vehicle (it stays down)."""
        return self.truth().crashed

    @property
    def crash_reason(self) -> str | None:
        """What the vehicle crashed on ("body touched occupied voxel [i, j, k]", "collision
        with vehicle 1 (sysid 2)", ...), None while it has not crashed."""
        return self.truth().crash_reason

    @property
    def collided_with_sysid(self) -> int | None:
        """The system id of the vehicle this one collided with (None: no collision)."""
        return self.truth().collided_with_sysid

    @property
    def in_air(self) -> bool:
        """True while flying."""
        return self.truth().in_air

    def wait_for(
        self, predicate: Callable[[VehicleTruth], bool], timeout_s: float, what: str = "state"
    ) -> VehicleTruth:
        """Poll the ground truth until ``predicate(state)``; raises SimError on timeout."""
        deadline = time.monotonic() + timeout_s
        while True:
            state = self._truth.latest(self.sysid)
            if state is not None and predicate(state):
                return state
            if time.monotonic() > deadline:
                raise SimError(f"vehicle {self.sysid}: timed out waiting for {what}: {state}")
            time.sleep(0.05)
