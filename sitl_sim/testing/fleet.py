"""``sitl_sim.Fleet``: simulated PX4-like vehicles for your own tests, started and stopped
from Python::

    with sitl_sim.Fleet(mission="missions/paper_4uav.toml", speed=10, seed=1) as fleet:
        url = fleet.vehicles[0].connection_url      # "udpin://127.0.0.1:14640"
        ...                                         # fly it with MAVSDK / pymavlink
        print(fleet.vehicles[0].position_world_m)   # ground truth from the simulator

``Fleet(vehicles=N, start_m=[(x, y, z), ...])`` starts N vehicles without a mission.
Starting reserves a free UDP port block (``sitl_sim.process.ports``: PX4 SITL's layout shifted by
an offset K that is never 0, so a real PX4 SITL and parallel test workers are safe), runs
``sitl-sim`` in its own process group, and returns once every vehicle heartbeats on the
ground-station port (and, with ``wait_armable``, reports it can arm: its NMPC solver is
loaded) and its ground truth has arrived. The simulator is stopped on ``with`` exit, by
``stop()``, when the Fleet is garbage-collected, at interpreter exit, and (Linux) when the
process that started it dies; stopping kills its whole process group.
"""

from __future__ import annotations

import contextlib
import socket
import subprocess
import tempfile
import weakref
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

from sitl_sim.errors import SimError
from sitl_sim.process.ports import HOST, PortBlock, PortsUnavailable, reserve_block
from sitl_sim.process.procgroup import group_pids
from sitl_sim.process.truth import ENV_PORT, TruthListener
from sitl_sim.testing.fleet_mavlink import (
    MAV_RESULT_ACCEPTED,
    FailureInjectionUnavailable,
    InjectionRefused,
    failure_codes,
    inject_failure,
    refusal,
    wait_heartbeats,
)
from sitl_sim.testing.fleet_options import FleetOptions, Point
from sitl_sim.testing.fleet_process import SimProcess
from sitl_sim.testing.fleet_vehicle import FleetVehicle

__all__ = ["FailureInjectionUnavailable", "Fleet", "InjectionRefused", "live_fleets"]

START_TIMEOUT_S = 120.0
"""Default wait for every vehicle (the first run ever may build the NMPC solver: ~1 min)."""
BIND_RETRIES = 3
"""Port blocks tried when another program grabs a probed port before the simulator binds."""
_LIVE: weakref.WeakSet[Fleet] = weakref.WeakSet()


def live_fleets() -> list[Fleet]:
    """The fleets of this process that are started and not stopped yet."""
    return list(_LIVE)


class Fleet:
    """A running ``sitl-sim`` (see the module docstring); a context manager."""

    def __init__(
        self,
        mission: str | Path | None = None,
        *,
        vehicles: int | None = None,
        start_m: Sequence[Sequence[float]] | None = None,
        speed: float = 1.0,
        seed: int | None = None,
        extra_args: Sequence[str] = (),
        log_dir: str | Path | None = None,
        port_offset: int | None = None,
        wait_armable: bool = True,
        start_timeout_s: float = START_TIMEOUT_S,
        allow_failure_injection: bool = True,
        output_path: str | Path | None = None,
    ) -> None:
        """Configure (nothing starts before ``start()`` / ``with``; bad arguments raise
        ConfigError here).

        ``mission``: a mission TOML (one vehicle per agent, its world for crash checks), or
        ``vehicles``: a number of vehicles, with ``start_m`` their world start positions
        (default 2 m apart along x). ``speed``: simulated seconds per wall second. ``seed``:
        of link impairment, gusts and position noise (None: the mission's ``[sim] seed``,
        else 0). ``extra_args``: more ``sitl-sim`` options (``--link-loss 0.2``,
        ``--workers 1``, ...). ``log_dir``: per-vehicle logs and tlogs (default: a new
        temporary folder, kept). ``port_offset``: use this offset K instead of a free one
        (its API ports are not probed: your clients may listen there already).
        ``wait_armable``: also wait until every vehicle can arm. ``allow_failure_injection``:
        SYS_FAILURE_EN = 1 for :meth:`inject`. ``output_path``: where sitl-sim's console
        output goes (default ``log_dir/sitl-sim.log``).
        """
        self.options = FleetOptions.of(
            mission, vehicles, start_m, speed, seed, allow_failure_injection, extra_args
        )
        """The simulator's options, typed (``options.argv``: its command line)."""
        resolved = self.options.resolve()
        self.mission = self.options.mission
        self.speed = self.options.speed
        self.seed = seed
        self.wait_armable = wait_armable
        self.start_timeout_s = start_timeout_s
        self._specs: tuple[tuple[int, Point], ...] = resolved.vehicles
        self.origin_lla = resolved.origin_lla
        self._signing_key = resolved.signing_secret
        self._offset = port_offset
        self.log_dir = Path(log_dir) if log_dir is not None else None
        self._output_path = Path(output_path) if output_path is not None else None
        self.vehicles: list[FleetVehicle] = []
        self.block: PortBlock | None = None
        self._proc: SimProcess | None = None
        self._truth: TruthListener | None = None
        self._finalizer: weakref.finalize[..., Any] | None = None

    # -- start / stop ----------------------------------------------------------------------
    def start(self) -> Fleet:
        """Start the simulator and wait until every vehicle is ready (raises SimError)."""
        if self._proc is not None:
            raise SimError("this Fleet is already started")
        if self.log_dir is None:
            self.log_dir = Path(tempfile.mkdtemp(prefix="sitl_sim-fleet-"))
        self.log_dir.mkdir(parents=True, exist_ok=True)
        for attempt in range(BIND_RETRIES):
            try:
                self._start_once()
                return self
            except _PortsTaken:
                self.stop()
                if self._offset is not None or attempt == BIND_RETRIES - 1:
                    raise PortsUnavailable(
                        "the fleet's UDP ports were taken while starting"
                    ) from None
            except BaseException:
                self.stop()
                raise
        raise AssertionError("unreachable")

    def _start_once(self) -> None:
        assert self.log_dir is not None
        n = len(self._specs)
        self.block = block = reserve_block(n, offset=self._offset)
        self._truth = truth = TruthListener()
        gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            try:
                gcs.bind((HOST, block.gcs_port))
            except OSError:
                raise _PortsTaken from None
            args = self.options.run_argv(block.offset, self.log_dir)
            output = self.sim_log_path
            assert output is not None
            self._proc = proc = SimProcess(
                args, output, {ENV_PORT: str(truth.port)}, block.lock_fds
            )
            self._finalizer = weakref.finalize(self, _cleanup, proc, truth, block)
            _LIVE.add(self)
            self.vehicles = [
                _vehicle(i, sysid, start, block, self.log_dir, truth, self.origin_lla)
                for i, (sysid, start) in enumerate(self._specs)
            ]
            try:
                wait_heartbeats(
                    gcs, {v.sysid for v in self.vehicles}, self.wait_armable,
                    self.start_timeout_s, proc.alive,
                )  # fmt: skip
            except SimError as exc:
                tail = proc.output_tail()
                if "cannot listen" in tail:
                    raise _PortsTaken from None
                raise SimError(f"{exc}; sitl-sim said: {tail or 'nothing'}") from None
        finally:
            gcs.close()
        for v in self.vehicles:
            v.fresh_truth(timeout_s=10.0)
        proc.note_group()

    def stop(self) -> int | None:
        """Stop the simulator, wait until none of its processes is left, free the ports;
        returns its exit code (None if it never started). Idempotent."""
        _LIVE.discard(self)
        code = self._proc.stop() if self._proc is not None else None
        if self._finalizer is not None:
            self._finalizer()
        if self._truth is not None:
            self._truth.close()  # also those of a start that failed before its finalizer
        if self.block is not None:
            self.block.release()
        return code

    def __enter__(self) -> Fleet:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    # -- state -----------------------------------------------------------------------------
    @property
    def port_offset(self) -> int:
        """The offset K of the fleet's ports (valid once started)."""
        if self.block is None:
            raise SimError("the fleet is not started")
        return self.block.offset

    @property
    def pid(self) -> int | None:
        """Process id of the simulator (also its process group id)."""
        return self._proc.pid if self._proc is not None else None

    def alive(self) -> bool:
        """True while the simulator runs."""
        return self._proc is not None and self._proc.alive()

    def wait(self, timeout_s: float | None = None) -> int | None:
        """Wait until the simulator exits by itself (or ``timeout_s`` passes); returns its
        exit code, None if it still runs."""
        if self._proc is None:
            return None
        with contextlib.suppress(subprocess.TimeoutExpired):
            return self._proc.proc.wait(timeout_s)
        return None

    def process_ids(self) -> list[int]:
        """Live processes of the simulator's process group (empty once stopped)."""
        return group_pids(self._proc.pid) if self._proc is not None else []

    def started_pids(self) -> list[int]:
        """Every process of the simulator seen while it ran (supervisor, workers...)."""
        return sorted(self._proc.seen_pids) if self._proc is not None else []

    def vehicle(self, sysid: int) -> FleetVehicle:
        """The vehicle with this system id."""
        for v in self.vehicles:
            if v.sysid == sysid:
                return v
        raise SimError(f"no vehicle with system id {sysid} in this fleet")

    @property
    def log_paths(self) -> list[Path]:
        """Each vehicle's JSON-lines run log."""
        return [v.log_path for v in self.vehicles]

    @property
    def tlog_paths(self) -> list[Path]:
        """Each vehicle's telemetry log (.tlog)."""
        return [v.tlog_path for v in self.vehicles]

    @property
    def sim_log_path(self) -> Path | None:
        """The simulator's console output (stdout and stderr): ``output_path`` if given,
        else ``sitl-sim.log`` in the log folder."""
        if self._output_path is not None:
            return self._output_path
        return self.log_dir / "sitl-sim.log" if self.log_dir is not None else None

    # -- failures --------------------------------------------------------------------------
    def inject(
        self,
        sysid: int,
        failure: str | int,
        failure_type: str | int = "off",
        instance: int = 0,
        timeout_s: float = 3.0,
    ) -> None:
        """Inject a failure into vehicle ``sysid`` with MAV_CMD_INJECT_FAILURE, PX4's way,
        over a side channel to the port the vehicle listens on. ``failure``: a FAILURE_UNIT
        name ("motor", "link_lost", "gps", ...) or number; ``failure_type``: "off", "ok"
        (clears it), ... Raises InjectionRefused (a SimError) if the vehicle refuses, its
        ``result`` the MAV_RESULT answered (FailureInjectionUnavailable for
        MAV_RESULT_UNSUPPORTED); a "link_lost" vehicle may go silent before it acknowledges:
        no answer then counts as done."""
        unit, kind = failure_codes(failure, failure_type)
        v = self.vehicle(sysid)
        if not self.alive():
            raise SimError("the fleet's simulator is not running")
        codes = (unit, kind, instance)
        result = inject_failure(v.listen_port, sysid, codes, timeout_s, self._signing_key)
        if result == MAV_RESULT_ACCEPTED or (result is None and failure in ("link_lost", 105)):
            return
        if result is None:
            raise SimError(f"vehicle {sysid} did not answer MAV_CMD_INJECT_FAILURE")
        raise refusal(sysid, failure, result)


class _PortsTaken(Exception):
    """The simulator could not bind a port that was free when probed."""


def _vehicle(
    i: int,
    sysid: int,
    start: Point,
    block: PortBlock,
    log_dir: Path,
    truth: TruthListener,
    origin_lla: Point,
) -> FleetVehicle:
    ports = (block.api_port(i), block.listen_port(i), block.gcs_port)
    return FleetVehicle(i, sysid, start, ports, log_dir, truth, origin_lla)


def _cleanup(proc: SimProcess, truth: TruthListener, block: PortBlock) -> None:
    try:
        proc.stop()
    finally:
        truth.close()
        block.release()
