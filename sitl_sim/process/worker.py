"""One worker of the simulator: a share of the vehicles stepped in lockstep.

Every 20 Hz control tick (see :mod:`sitl_sim.process.runner` for the process layout) a worker reads
every vehicle's socket, asks each autopilot for its NMPC reference, runs one NMPC solve per
flying vehicle, integrates ONE vectorised plant (arrays of shape (n, 8)) for all of its
vehicles in the wind of :mod:`sitl_sim.dynamics.disturbance`, and then checks, for each vehicle:
its body against the world's occupied voxels (:mod:`sitl_sim.dynamics.crash_check`, above the ground
of :mod:`sitl_sim.dynamics.ground`), and against every other vehicle of the simulator, also those of
other workers, through the shared board of :mod:`sitl_sim.dynamics.contact_board`. A crashed vehicle
(a wreck) keeps being integrated without thrust: it falls to the ground under it. Then the
telemetry that is due is sent, with the reported position's noise.
"""

from __future__ import annotations

import json
import select
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gcs.frames import GeoOrigin
from sitl_sim.autopilot import fence_guard
from sitl_sim.dynamics.clock import SimClock
from sitl_sim.dynamics.contact import ABSENT, IN_AIR, ON_GROUND, collision_text
from sitl_sim.dynamics.contact_board import ContactBoard
from sitl_sim.dynamics.disturbance import Disturbances
from sitl_sim.dynamics.ground import GroundModel, HeightMap
from sitl_sim.errors import SolverBuildError
from sitl_sim.mavlink.fault_config import install
from sitl_sim.mavlink.log_guard import log_failed
from sitl_sim.mavlink.vehicle import Vehicle, VehicleSpec
from sitl_sim.process.avoidance import WorkerAvoidance
from sitl_sim.process.lockstep import MAX_WAIT_S, Lockstep
from sitl_sim.process.tick_stats import TickTimes

if TYPE_CHECKING:
    from sitl_sim.nmpc import NmpcConfig
    from sitl_sim.process.runner import SimConfig


class Worker:
    """Steps a share of the vehicles in lockstep."""

    def __init__(
        self,
        config: SimConfig,
        specs: list[VehicleSpec],
        worker_id: int,
        board: Any = None,
        ticks: Any = None,
    ) -> None:
        """``board``: the Supervisor's shared contact board (None: a board of this process);
        ``ticks``: the shared ticks of :mod:`sitl_sim.process.lockstep` (None: not in step)."""
        from sitl_sim.dynamics.plant import Plant, hover_input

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
        fence = fence_guard.world_fence(config.mission_path, config.flight.body_radius_m)
        for v in self.vehicles:
            install(v, config.faults)
            fence_guard.install(v, fence)  # the world's geofence (none without a mission)
        self.plant = Plant(rate_hz=config.rates.plant_hz)
        self.n = len(self.vehicles)
        self.u = np.zeros((self.n, 3))
        self.u_prev = hover_input(self.n)
        self.solvers: list[Any] = []
        self.nmpc_config: NmpcConfig | None = None
        """The problem the solvers are built for (its horizon and step shape each reference)."""
        self.solver_error: str | None = None
        self.crash: Any = None
        """Built with the solvers, after the vehicles heartbeat (nobody flies before)."""
        self.tick_ms = TickTimes()
        self._weights: list[tuple[int, Any]] = [(-1, None)] * self.n
        self._socks = [v.endpoint.sock for v in self.vehicles]
        self._by_fd = {v.endpoint.fileno(): v for v in self.vehicles}
        n_all = len(config.vehicles)
        self.board = ContactBoard(board, n_all) if board is not None else ContactBoard.local(n_all)
        self.lockstep = Lockstep(ticks, worker_id) if ticks is not None else None
        self.indices = np.array([s.index for s in specs], dtype=np.int64)
        self._local = {s.index: v for s, v in zip(specs, self.vehicles, strict=True)}
        self._sysid_of = {s.index: s.sysid for s in config.vehicles}
        self.avoidance = WorkerAvoidance(self.board, self.indices, self.vehicles)
        """Onboard collision avoidance: the radio, neighbour slots, avoiding solvers."""
        self.disturbances = Disturbances(
            config.disturbances, [s.sysid for s in specs], config.rates.tick_s
        )

    def load_solvers(self) -> None:
        """Build the world models (crash checker, height map) and one NMPC solver per
        vehicle (runs in a thread)."""
        try:
            self.crash, height_map = _world_models(self.config)
        except Exception as exc:
            self.solver_error = f"world unavailable: {exc}"
            print(f"sitl-sim: error: {self.solver_error}", file=sys.stderr)
            return
        if height_map is not None:
            for g in self.grounds:
                g.attach(height_map)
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
        self.avoidance.load(backend)
        self.solvers, self.nmpc_config = solvers, cfg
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
                if not self._waits_for_peers(deadline):
                    return
                timeout = 0.002
            readable, _, _ = select.select(self._socks, [], [], timeout)
            wall = time.monotonic()
            for sock in readable:
                self._by_fd[sock.fileno()].receive(t, wall)

    def _waits_for_peers(self, deadline: float) -> bool:
        """True while this worker is ahead of the slowest one (for at most MAX_WAIT_S)."""
        ls = self.lockstep
        if ls is None or time.monotonic() - deadline > MAX_WAIT_S:
            return False
        return ls.ahead(self.clock.tick)

    def step(self) -> None:
        """One control tick for every vehicle."""
        started = time.perf_counter()
        t = self.clock.sim_time_s
        wall = time.monotonic()
        ms = self.clock.time_boot_ms
        cfg = self.nmpc_config
        used: list[Any] = [None] * self.n
        refs: list[Any] = [None] * self.n
        weights: list[Any] = [None] * self.n
        self.avoidance.refresh()
        for i, v in enumerate(self.vehicles):
            v.set_time(t, ms)
            v.receive(t, wall)
            ref = v.reference(t, wall, cfg.horizon, cfg.ts_s) if cfg and self.solvers else None
            if ref is None or cfg is None:
                self.u[i] = 0.0
                if self.solvers:
                    self.solvers[i].reset()
            else:
                solver = self.avoidance.solver_for(i, t, ref, self.solvers[i], cfg)
                refs[i], weights[i] = ref, self._weights_for(i)
                self.u[i] = solver.solve(v.x, self.u_prev[i], ref, weights[i])
                used[i] = solver
        if cfg is not None:
            x = np.stack([v.x for v in self.vehicles])
            # avoiding solves where a plain path cuts a neighbour's distance, then broadcasts
            rows = self.avoidance.settle(x, used, self.u, self.u_prev, refs, weights, cfg)
            self.avoidance.after_solves(t, wall, x, used, self.clock.tick, cfg, rows)
        self.u_prev[:] = self.u
        self._integrate()
        if self.lockstep is not None:
            self.lockstep.publish(self.clock.tick)
        self.tick_ms.add((time.perf_counter() - started) * 1e3)

    def _integrate(self) -> None:
        x = np.stack([v.x for v in self.vehicles])
        ground = np.array(
            [
                g.height_m(float(p[0]), float(p[1]), float(p[2]))
                for g, p in zip(self.grounds, x, strict=True)
            ]
        )
        self.disturbances.step()
        wind = self.disturbances.wind_mps if self.disturbances.has_wind else None
        x = self.plant.step(x, self.u, ground, wind, periods=self.rates.substeps)
        self.clock.advance()
        t = self.clock.sim_time_s
        ms = self.clock.time_boot_ms
        errors = self.disturbances.position_error_m
        for i, v in enumerate(self.vehicles):
            v.set_time(t, ms)
            v.position_error_m = errors[i]
            if v.autopilot.crashed:  # a wreck falls without thrust until it rests
                v.x = x[i].copy()
                continue
            v.after_step(t, x[i], self.rates.tick_s, float(self.u[i, 0]))
            if self.crash is not None and v.autopilot.in_air:
                voxel = self.crash.touched_voxel(v.x[0:3], float(ground[i]))
                if voxel is not None:
                    v.crash(t, f"body touched occupied voxel {list(voxel)}")
        self._check_contacts(t)
        for v in self.vehicles:
            v.send_telemetry(self.clock.tick)

    def _check_contacts(self, t: float) -> None:
        """Publish this worker's vehicles on the board, crash every pair that touches."""
        states = np.array(
            [
                ABSENT if v.autopilot.crashed else (IN_AIR if v.autopilot.in_air else ON_GROUND)
                for v in self.vehicles
            ]
        )
        self.board.write_many(self.indices, np.stack([v.x for v in self.vehicles]), states, t)
        self.avoidance.watch(t)
        radius_m = self.config.flight.body_radius_m
        for mine, other in self.board.resolve(self.indices, radius_m, at_t_s=t):
            self._collide(t, mine, other)

    def _collide(self, t: float, index: int, other: int) -> None:
        v = self._local[index]
        if v.autopilot.crashed:
            return
        other_sysid = self._sysid_of[other]
        v.crash(t, collision_text(other, other_sysid), other_sysid=other_sysid)
        self.board.write(index, v.x, ABSENT, t)

    def close(self) -> None:
        """Close every vehicle and write the worker's stats."""
        for v in self.vehicles:
            v.close()
        if self.config.log_dir:
            stats = self.stats()
            path = Path(self.config.log_dir) / f"worker-{self.worker_id}.json"
            try:
                path.write_text(json.dumps(stats) + "\n", encoding="utf-8")
            except OSError as exc:  # a full disk: the stats are lost, nothing else
                log_failed(str(path), exc)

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
            "ca_avoiding_solves": self.avoidance.avoid_solves,
            "ca_plain_kept": self.avoidance.plain_kept,
            "ca_brakes": self.avoidance.brakes,
            "closest_approach_m": self.avoidance.closest_m,
            "closest_approach_at": self.avoidance.closest_at,
        }


def _world_models(config: SimConfig) -> tuple[Any, HeightMap | None]:
    """The crash checker and the height map of the mission's world (None, None without)."""
    if config.mission_path is None:
        return None, None
    from gcs.mission.spec import load_mission
    from gcs.planning.world import VoxelWorld
    from sitl_sim.dynamics.crash_check import CrashChecker

    mission = load_mission(config.mission_path)
    world = VoxelWorld.from_spec(mission.world)
    return CrashChecker(world, config.flight.body_radius_m), HeightMap(world)
