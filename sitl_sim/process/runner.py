"""Process layout of the simulator: a supervisor and W workers, each stepping many vehicles.

PX4 SITL runs one process per vehicle (each with its own simulator). Here the main process
only supervises: it spawns W worker processes (multiprocessing, "spawn" start method) and
gives worker k the vehicles k, k + W, k + 2 W, ... Each worker steps its vehicles in
lockstep: every 20 Hz control tick it reads every vehicle's socket, asks each autopilot for
its NMPC reference, runs one NMPC solve per flying vehicle, integrates ONE vectorised plant
(arrays of shape (n, 8)) for all of its vehicles, checks crashes and sends the telemetry
that is due. One process per core with vectorised plants avoids the per-process overhead
(interpreter, imports, scheduler wake-ups, a plant call per vehicle) that would not let 64
vehicles run in real time on 2 cores; W defaults to min(2, cores, N). Measured with
``bench/sitl_scale.py`` on this 2-core machine (shared with other jobs, load average 3 to 6):
64 vehicles hold real time (real-time factor 1.00) hovering and flying missions, with NMPC
at 20 Hz each; free-running they reach 1.6 to 3.7 x real time, 4 vehicles 18 to 30 x.

Between ticks a worker sleeps in select() on its sockets so commands are answered at once.
The NMPC solvers are loaded in a background thread so that vehicles heartbeat immediately;
until they are loaded, arming is refused ("NMPC solver not ready"). Stopping: SIGINT /
SIGTERM on the supervisor sets a shared event; workers finish their tick, close their
sockets, write their stats and exit; a worker whose supervisor disappears exits by itself;
a worker that dies is reported and the whole simulator stops.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from gcs.mission.spec import FlightSpec
from sitl_sim.dynamics import contact_board
from sitl_sim.dynamics.clock import Rates
from sitl_sim.dynamics.disturbance import DisturbanceConfig
from sitl_sim.dynamics.plant import Plant
from sitl_sim.errors import SimError
from sitl_sim.mavlink.fault_config import FaultConfig
from sitl_sim.mavlink.vehicle import VehicleSpec
from sitl_sim.process import lifetime, lockstep
from sitl_sim.process.truth import TruthPublisher
from sitl_sim.process.worker import Worker

STOP_POLL_S = 0.1
"""How often the supervisor checks its workers, s."""
JOIN_TIMEOUT_S = 5.0
"""How long the supervisor waits for a worker to exit before killing it, s."""


@dataclass(frozen=True)
class SimConfig:
    """Everything a worker needs (picklable for the spawn start method)."""

    vehicles: tuple[VehicleSpec, ...]
    origin_lla: tuple[float, float, float]
    floor_z_m: float
    flight: FlightSpec = field(default_factory=FlightSpec)
    mission_path: str | None = None
    speed: float = 1.0
    seed: int = 0
    rates: Rates = field(default_factory=Rates)
    backend: str = "open"
    log_dir: str | None = None
    faults: FaultConfig = field(default_factory=FaultConfig)
    """Link impairment, scheduled failures, signing (sitl_sim.mavlink.fault_config)."""
    disturbances: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    """Wind, gusts and position noise (sitl_sim.dynamics.disturbance)."""
    params: tuple[tuple[str, float], ...] = ()
    """Parameter values every vehicle starts with instead of the defaults (``--param``)."""
    resume_window_s: float = 0.0
    """Stop after this many wall seconds without any ground-station HEARTBEAT (0: never)."""
    exit_with_parent: bool = False
    """Stop when the process that started the simulator is gone."""


class WorkerFailed(Exception):
    """A worker could not start (carries its message)."""


# -- worker ---------------------------------------------------------------------------------
def worker_main(
    config: SimConfig,
    specs: list[VehicleSpec],
    worker_id: int,
    stop: Any,
    status: Any,
    gcs_heard: Any = None,
    board: Any = None,
    ticks: Any = None,
) -> None:
    """Entry point of a worker process (``gcs_heard[worker_id]``: the monotonic time of the
    last ground-station HEARTBEAT any of its vehicles received, for the resume window;
    ``board``: the shared contact board of :mod:`sitl_sim.dynamics.contact_board`; ``ticks``: the
    workers' shared ticks of :mod:`sitl_sim.process.lockstep`)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        # numba's start-up (a compile on the first run) before the simulated clock starts:
        # a stall after it would be caught up in a burst of ticks and of telemetry
        Plant().warm()
        worker = Worker(config, specs, worker_id, board, ticks)
    except SimError as exc:
        status.put(("error", worker_id, str(exc)))
        sys.exit(2)
    except Exception as exc:
        status.put(("error", worker_id, f"{type(exc).__name__}: {exc}"))
        sys.exit(2)
    lifetime.apply_params(worker.vehicles, config.params)
    for v in worker.vehicles:
        dests = ", ".join(f"{h}:{p}" for h, p in v.spec.destinations)
        print(
            f"sitl-sim: vehicle {v.spec.index} (sysid {v.sysid}) ready: listening on "
            f"{v.spec.listen[0]}:{v.spec.listen[1]}, sending to {dests}",
            flush=True,
        )
    status.put(("ready", worker_id, ""))
    threading.Thread(target=worker.load_solvers, daemon=True).start()
    parent = mp.parent_process()
    truth = TruthPublisher.from_env(worker_id)  # ground truth for sitl_sim.Fleet
    try:
        while not stop.is_set():
            if worker.solver_error is not None:  # no world or no NMPC: nothing can fly
                raise SystemExit(2)
            worker.wait_for_tick()
            worker.step()
            if truth is not None:
                truth.publish(worker.clock.sim_time_s, worker.vehicles)
            if worker.clock.tick % 20 == 0 and parent is not None and not parent.is_alive():
                break
            lifetime.report_heard(worker.vehicles, worker.clock.tick, gcs_heard, worker_id)
    finally:
        worker.close()
        if truth is not None:
            truth.close()


# -- supervisor -----------------------------------------------------------------------------
def split(specs: tuple[VehicleSpec, ...], workers: int) -> list[list[VehicleSpec]]:
    """Vehicles k, k + W, ... go to worker k."""
    return [list(specs[k::workers]) for k in range(workers) if specs[k::workers]]


class Supervisor:
    """Starts the workers, waits for them, stops them on a signal."""

    def __init__(self, config: SimConfig, workers: int) -> None:
        self.config = config
        ctx = mp.get_context("spawn")
        self.stop = ctx.Event()
        self.status: Any = ctx.Queue()
        shares = split(config.vehicles, workers)
        self.lifetime = lifetime.Lifetime(
            ctx, len(shares), config.resume_window_s, config.exit_with_parent
        )
        self.board = contact_board.create(ctx, len(config.vehicles))
        """Positions and contact marks of every vehicle, shared by the workers."""
        self.ticks = lockstep.create(ctx, len(shares))
        """Every worker's tick: none runs ahead of the slowest (one fleet time)."""
        self.procs = [
            ctx.Process(
                target=worker_main,
                args=(
                    config,
                    share,
                    k,
                    self.stop,
                    self.status,
                    self.lifetime.gcs_heard,
                ),
                kwargs={"board": self.board, "ticks": self.ticks},
                name=f"sitl-sim-worker-{k}",
                daemon=False,
            )
            for k, share in enumerate(shares)
        ]
        self._signalled = False

    def _on_signal(self, signum: int, frame: Any) -> None:
        self._signalled = True
        self.stop.set()

    def run(self) -> int:
        """Run until a signal or a worker failure; returns the exit code."""
        signal.signal(signal.SIGINT, self._on_signal)
        signal.signal(signal.SIGTERM, self._on_signal)
        for p in self.procs:
            p.start()
        try:
            code = self._wait_ready()
            if code == 0:
                code = self._watch()
        finally:
            self._shutdown()
        return code

    def _wait_ready(self) -> int:
        ready = 0
        while ready < len(self.procs) and not self._signalled:
            try:
                kind, worker_id, message = self.status.get(timeout=STOP_POLL_S)
            except Exception:
                if self._dead_worker() is not None:
                    return self._report_dead()
                continue
            if kind == "error":
                print(f"sitl-sim: error: worker {worker_id}: {message}", file=sys.stderr)
                return 2
            ready += 1
        return 0

    def _dead_worker(self) -> mp.process.BaseProcess | None:
        for p in self.procs:
            if not p.is_alive() and p.exitcode is not None:
                return p
        return None

    def _report_dead(self) -> int:
        p = self._dead_worker()
        if p is not None:
            print(f"sitl-sim: error: {p.name} died (exit code {p.exitcode})", file=sys.stderr)
            if p.exitcode == 2:  # the worker found bad input (world or map): pass it on
                return 2
        return 1

    def _watch(self) -> int:
        while not self._signalled:
            time.sleep(STOP_POLL_S)
            if not self._signalled and self._dead_worker() is not None:
                return self._report_dead()
            why = self.lifetime.reason_to_stop()
            if why is not None:
                print(f"sitl-sim: {why}: stopping", file=sys.stderr, flush=True)
                return 0
        return 0

    def _shutdown(self) -> None:
        self.stop.set()
        deadline = time.monotonic() + JOIN_TIMEOUT_S
        for p in self.procs:
            if p.pid is None:
                continue
            p.join(max(0.0, deadline - time.monotonic()))
            if p.is_alive():
                p.kill()
                p.join(1.0)


def default_workers(n_vehicles: int) -> int:
    """min(2, cores, N)."""
    return max(1, min(2, os.cpu_count() or 1, n_vehicles))
