"""Several vehicles flown in closed loop in one process, each avoiding the others' predictions.

Each control period every vehicle picks its neighbours from the others' broadcasts of the
previous period (a perfect radio: :mod:`sitl_sim.nmpc.neighbours` aligns them in time), solves
its avoiding NMPC, and the RK4 plant moves every vehicle. Used by tests and the benchmark: the
simulator's own radio lives in the worker processes.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from sitl_sim.autopilot.reference import Reference
from sitl_sim.dynamics.plant import Plant
from sitl_sim.nmpc.avoid_solver import AvoidingSolver
from sitl_sim.nmpc.model import FloatArray
from sitl_sim.nmpc.neighbours import (
    KEEP_RIGHT_M,
    Broadcast,
    aligned,
    broadcast_positions,
    pick,
)

DEFAULT_RADIUS_M = 5.0
"""Neighbours whose predicted gap is within this distance get a slot, m."""


@dataclass(frozen=True)
class FleetRun:
    """States at each control instant (steps + 1, n, 8), solve times (steps, n), brakes (n,)."""

    times_s: FloatArray
    states: FloatArray
    solve_times_s: FloatArray
    brakes: list[int]

    def pair_distances_m(self) -> FloatArray:
        """Smallest distance between centres over the vehicle pairs at each instant."""
        p = self.states[:, :, 0:3]
        n = p.shape[1]
        diff = p[:, :, None, :] - p[:, None, :, :]
        dist = np.linalg.norm(diff, axis=3)
        dist[:, np.arange(n), np.arange(n)] = np.inf
        smallest: FloatArray = dist.min(axis=(1, 2))
        return smallest

    def min_separation_m(self) -> float:
        """Smallest distance between any two centres over the whole run, m."""
        return float(self.pair_distances_m().min())


def fly_fleet(
    solvers: list[AvoidingSolver],
    references: list[Reference],
    x0: FloatArray,
    steps: int,
    separation_m: float,
    avoid: bool = True,
    radius_m: float = DEFAULT_RADIUS_M,
    keep_right_m: float = KEEP_RIGHT_M,
    plant_rate_hz: float = 200.0,
) -> FleetRun:
    """Fly every vehicle ``steps`` control periods from x0 (n, 8)."""
    config = solvers[0].config
    ts_s, horizon = config.ts_s, config.horizon
    plant = Plant(config.plant, plant_rate_hz)
    n_sub = plant.substeps_for(1.0 / ts_s)
    n = len(solvers)
    x = np.asarray(x0, dtype=np.float64).copy()
    u_prev = np.tile(config.u_hover, (n, 1))
    u = u_prev.copy()
    casts = [Broadcast(i, 0.0, ts_s, np.repeat(x[i : i + 1, 0:3], 2, axis=0)) for i in range(n)]
    states, timings = [x.copy()], []
    for k in range(steps):
        t_s = k * ts_s
        views = [aligned(b, t_s, horizon, ts_s) for b in casts]
        row = []
        for i, solver in enumerate(solvers):
            others = [views[j] for j in range(n) if j != i]
            x_ref = references[i].horizon(t_s, horizon, ts_s)
            if avoid and others:
                own = views[i][0]
                slots, dist = pick(
                    own,
                    np.stack([o[0] for o in others]),
                    np.array([separation_m + o[1] for o in others]),
                    solver.avoid.neighbours,
                    radius_m,
                    x_ref[:, 3:5].mean(axis=0),
                    keep_right_m,
                )
                solver.set_neighbours(slots, dist)
            else:
                solver.set_neighbours(np.empty((0, horizon, 3)), separation_m)
            start = time.perf_counter()
            u[i] = solver.solve(x[i], u_prev[i], x_ref)
            row.append(time.perf_counter() - start)
        rows = broadcast_positions(x, np.stack([s.predicted_inputs for s in solvers]), config)
        casts = [Broadcast(i, t_s, ts_s, rows[i]) for i in range(n)]
        x = plant.run(x, u, n_sub)
        u_prev = u.copy()
        states.append(x.copy())
        timings.append(row)
    return FleetRun(
        times_s=ts_s * np.arange(steps + 1, dtype=np.float64),
        states=np.array(states),
        solve_times_s=np.array(timings),
        brakes=[s.brakes for s in solvers],
    )
