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

import json
import multiprocessing as mp
import os
import select
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gcs.frames import GeoOrigin
from gcs.mission import FlightSpec
from sitl_sim.clock import Rates, SimClock
from sitl_sim.errors import SimError, SolverBuildError
from sitl_sim.fault_config import FaultConfig, install
from sitl_sim.ground import GroundModel
from sitl_sim.tick_stats import TickTimes
from sitl_sim.truth import TruthPublisher
from sitl_sim.vehicle import Vehicle, VehicleSpec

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
    """Link impairment, scheduled failures, signing (sitl_sim.fault_config)."""


class WorkerFailed(Exception):
    """A worker could not start (carries its message)."""


# -- worker ---------------------------------------------------------------------------------
class Worker:
    """Steps a share of the vehicles in lockstep."""

    def __init__(self, config: SimConfig, specs: list[VehicleSpec], worker_id: int) -> None:
        from sitl_sim.plant import Plant, hover_input

        self.config = config
        self.worker_id = worker_id
        self.rates = config.rates
        self.clock = SimClock(config.rates, config.speed)
        origin = GeoOrigin(*config.origin_lla)
        # each vehicle stands on its own launch pad; other vehicles' pads are not in its way
        # (the planner does not know them, so they must not be invisible obstacles)
        self.grounds = [GroundModel(config.floor_z_m, [s.start_m]) for s in specs]
        self.vehicles = [
            Vehicle(s, config.rates, origin, g, config.flight)
            for s, g in zip(specs, self.grounds, strict=True)
        ]
        for v in self.vehicles:
            install(v, config.faults)
        self.plant = Plant(rate_hz=config.rates.plant_hz)
        self.n = len(self.vehicles)
        self.u = np.zeros((self.n, 3))
        self.u_prev = hover_input(self.n)
        self.solvers: list[Any] = []
        self.solver_error: str | None = None
        self.crash: Any = None
        """Built with the solvers, after the vehicles heartbeat (nobody flies before)."""
        self.tick_ms = TickTimes()
        self._weights: list[tuple[int, Any]] = [(-1, None)] * self.n
        self._socks = [v.endpoint.sock for v in self.vehicles]
        self._by_fd = {v.endpoint.fileno(): v for v in self.vehicles}

    def load_solvers(self) -> None:
        """Build the crash checker and one NMPC solver per vehicle (runs in a thread)."""
        try:
            self.crash = _crash_checker(self.config)
        except Exception as exc:
            self.solver_error = f"world unavailable: {exc}"
            print(f"sitl-sim: error: {self.solver_error}", file=sys.stderr)
            return
        from sitl_sim.nmpc import Backend, NmpcConfig, make_solver

        cfg = NmpcConfig()
        backend: Backend = "ipopt" if self.config.backend == "ipopt" else "open"
        try:
            try:
                solvers = [make_solver(cfg, backend) for _ in self.vehicles]
            except SolverBuildError as exc:
                if backend != "open":
                    raise
                print(
                    f"sitl-sim: worker {self.worker_id}: OpEn solver unavailable ({exc}); "
                    "falling back to the IPOPT backend (slower)",
                    file=sys.stderr,
                )
                solvers = [make_solver(cfg, "ipopt") for _ in self.vehicles]
        except Exception as exc:
            self.solver_error = f"NMPC solver unavailable: {exc}"
            print(f"sitl-sim: error: {self.solver_error}", file=sys.stderr)
            return
        self.solvers = solvers
        for v in self.vehicles:
            v.autopilot.solver_ready = True

    def _weights_for(self, i: int) -> Any:
        from sitl_sim.nmpc import NmpcWeights

        v = self.vehicles[i]
        version, w = self._weights[i]
        if version != v.params.version or w is None:
            p = v.params
            w = NmpcWeights(
                tuple(p.get(f"NMPC_QX{k}") for k in range(8)),
                tuple(p.get(f"NMPC_QU{k}") for k in range(3)),
                tuple(p.get(f"NMPC_QDU{k}") for k in range(3)),
            )
            self._weights[i] = (v.params.version, w)
        return w

    def wait_for_tick(self) -> None:
        """Answer packets until the next tick is due."""
        deadline = self.clock.next_deadline_wall()
        t = self.clock.sim_time_s
        while True:
            timeout = deadline - time.monotonic()
            if timeout <= 0.0:
                return
            readable, _, _ = select.select(self._socks, [], [], timeout)
            wall = time.monotonic()
            for sock in readable:
                self._by_fd[sock.fileno()].receive(t, wall)

    def step(self) -> None:
        """One control tick for every vehicle."""
        started = time.perf_counter()
        t = self.clock.sim_time_s
        wall = time.monotonic()
        ms = self.clock.time_boot_ms
        horizon, ts = 20, self.rates.tick_s
        for i, v in enumerate(self.vehicles):
            v.set_time(t, ms)
            v.receive(t, wall)
            ref = v.reference(t, wall, horizon, ts) if self.solvers else None
            if ref is None:
                self.u[i] = 0.0
                if self.solvers:
                    self.solvers[i].reset()
            else:
                self.u[i] = self.solvers[i].solve(v.x, self.u_prev[i], ref, self._weights_for(i))
        self.u_prev[:] = self.u
        self._integrate()
        self.tick_ms.add((time.perf_counter() - started) * 1e3)

    def _integrate(self) -> None:
        x = np.stack([v.x for v in self.vehicles])
        ground = np.array(
            [g.height_m(float(p[0]), float(p[1])) for g, p in zip(self.grounds, x, strict=True)]
        )
        for _ in range(self.rates.substeps):
            x = self.plant.step(x, self.u, ground)
        self.clock.advance()
        t = self.clock.sim_time_s
        ms = self.clock.time_boot_ms
        for i, v in enumerate(self.vehicles):
            v.set_time(t, ms)
            if v.autopilot.crashed:
                continue
            v.after_step(t, x[i], self.rates.tick_s)
            if self.crash is not None and v.autopilot.in_air:
                voxel = self.crash.touched_voxel(v.x[0:3], float(ground[i]))
                if voxel is not None:
                    v.crash(t, f"body touched occupied voxel {list(voxel)}")
        for v in self.vehicles:
            v.send_telemetry(self.clock.tick)

    def close(self) -> None:
        """Close every vehicle and write the worker's stats."""
        for v in self.vehicles:
            v.close()
        if self.config.log_dir:
            stats = self.stats()
            path = Path(self.config.log_dir) / f"worker-{self.worker_id}.json"
            path.write_text(json.dumps(stats) + "\n", encoding="utf-8")

    def stats(self) -> dict[str, Any]:
        """Timing summary of this worker."""
        median_ms, p99_ms = self.tick_ms.summary()
        return {
            "worker": self.worker_id,
            "vehicles": [v.sysid for v in self.vehicles],
            "sim_time_s": self.clock.sim_time_s,
            "wall_time_s": time.monotonic() - self.clock.started_wall,
            "real_time_factor": self.clock.real_time_factor(),
            "lag_events": self.clock.lag_events,
            "tick_ms_median": median_ms,
            "tick_ms_p99": p99_ms,
        }


def _crash_checker(config: SimConfig) -> Any:
    if config.mission_path is None:
        return None
    from gcs.mission import load_mission
    from gcs.world import VoxelWorld
    from sitl_sim.crash_check import CrashChecker

    mission = load_mission(config.mission_path)
    return CrashChecker(VoxelWorld.from_spec(mission.world), config.flight.body_radius_m)


def worker_main(
    config: SimConfig, specs: list[VehicleSpec], worker_id: int, stop: Any, status: Any
) -> None:
    """Entry point of a worker process."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        worker = Worker(config, specs, worker_id)
    except SimError as exc:
        status.put(("error", worker_id, str(exc)))
        sys.exit(2)
    except Exception as exc:
        status.put(("error", worker_id, f"{type(exc).__name__}: {exc}"))
        sys.exit(2)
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
        self.procs = [
            ctx.Process(
                target=worker_main,
                args=(config, share, k, self.stop, self.status),
                name=f"sitl-sim-worker-{k}",
                daemon=False,
            )
            for k, share in enumerate(split(config.vehicles, workers))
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
