"""Compatibility shim for tests written before ``sitl_sim.Fleet``: ``start_sim`` over Fleet.

New tests use the pytest plugin's ``sitl_fleet`` / ``sitl_vehicle`` fixtures (marker
``@pytest.mark.sitl(...)``) or ``sitl_sim.Fleet`` directly: a Fleet picks and locks a free
port block itself. ``start_sim(args, port_offset(k), n_vehicles=N)`` still runs
``sitl-sim ARGS`` at a fixed offset (tests that bind the vehicles' API ports before the
simulator starts need one); the Fleet locks that block, waits for every vehicle and stops
the whole process group on ``stop()`` / ``with`` exit / interpreter exit.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from types import TracebackType

from sitl_sim import Fleet


class SimHandle:
    """A running simulator (a thin view of its ``sitl_sim.Fleet``)."""

    def __init__(self, fleet: Fleet) -> None:
        self.fleet = fleet
        self.port_offset = fleet.port_offset
        self.n_vehicles = len(fleet.vehicles)
        self.log_dir = fleet.log_dir

    def api_port(self, i: int) -> int:
        """Port a client listens on for vehicle i (udpin)."""
        return self.fleet.vehicles[i].api_port

    def vehicle_port(self, i: int) -> int:
        """Port vehicle i listens on."""
        return self.fleet.vehicles[i].listen_port

    @property
    def gcs_port(self) -> int:
        """Ground-station port every vehicle also sends to."""
        return self.fleet.vehicles[0].gcs_port

    def alive(self) -> bool:
        """True while the simulator runs."""
        return self.fleet.alive()

    def stop(self) -> int | None:
        """Stop the simulator and its whole process group; returns the exit code."""
        return self.fleet.stop()

    def group_alive(self) -> bool:
        """True while any live process of the simulator's group remains."""
        return bool(self.fleet.process_ids())

    def __enter__(self) -> SimHandle:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()


def port_offset(k: int) -> int:
    """A port offset for test number k, distinct per pytest-xdist worker."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    index = int(worker[2:]) if worker[2:].isdigit() else 0
    return 1000 + 2000 * index + 100 * k


def start_sim(
    args: list[str],
    port_offset: int,
    n_vehicles: int,
    log_dir: Path | None = None,
    wait_armable: bool = True,
    timeout_s: float = 120.0,
    stderr_path: Path | None = None,
) -> SimHandle:
    """``sitl-sim ARGS --port-offset K`` as a started Fleet (exactly these options: no
    failure injection unless ARGS allow it)."""
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--mission", type=Path)
    parser.add_argument("--vehicles", type=int)
    parser.add_argument("--start-m", action="append", default=[])
    parser.add_argument("--speed", type=float, default=1.0)
    parser.add_argument("--seed", type=int, default=0)
    known, extra = parser.parse_known_args(args)
    fleet = Fleet(
        known.mission,
        vehicles=known.vehicles,
        start_m=[[float(v) for v in s.split(",")] for s in known.start_m] or None,
        speed=known.speed,
        seed=known.seed,
        extra_args=extra,
        log_dir=log_dir,
        port_offset=port_offset,
        wait_armable=wait_armable,
        start_timeout_s=timeout_s,
        allow_failure_injection=False,
        output_path=stderr_path,
    ).start()
    if len(fleet.vehicles) != n_vehicles:
        fleet.stop()
        raise AssertionError(f"expected {n_vehicles} vehicles, sitl-sim has {len(fleet.vehicles)}")
    return SimHandle(fleet)
