"""One vehicle flown in closed loop: NMPC at 1/Ts on the RK4 plant (used by tests and bench)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from sitl_sim.autopilot.reference import Reference
from sitl_sim.dynamics.plant import NU, NX, Plant
from sitl_sim.nmpc.base import NmpcSolver
from sitl_sim.nmpc.model import FloatArray, NmpcWeights


@dataclass(frozen=True)
class ClosedLoopRun:
    """States at each control instant (steps + 1, 8), inputs applied (steps, 3), timings."""

    times_s: FloatArray
    states: FloatArray
    inputs: FloatArray
    solve_times_s: FloatArray
    references: FloatArray
    """Reference state at each control instant (steps + 1, 8)."""
    fallbacks: int

    def tracking_error_m(self) -> FloatArray:
        """Position error to the reference at each control instant, m."""
        err: FloatArray = np.linalg.norm(self.states[:, 0:3] - self.references[:, 0:3], axis=1)
        return err


def fly(
    solver: NmpcSolver,
    plant: Plant,
    reference: Reference,
    x0: FloatArray,
    steps: int,
    weights: NmpcWeights | None = None,
) -> ClosedLoopRun:
    """Fly ``steps`` control periods from x0, timing each solve."""
    ts_s = solver.config.ts_s
    n_sub = plant.substeps_for(1.0 / ts_s)
    horizon = solver.config.horizon
    x = np.asarray(x0, dtype=np.float64).reshape(1, NX).copy()
    u_prev = solver.config.u_hover
    states, inputs, timings = [x[0].copy()], [], []
    refs = [reference.horizon(-ts_s, 1, ts_s)[0]]
    fallbacks = 0
    for k in range(steps):
        t_s = k * ts_s
        x_ref = reference.horizon(t_s, horizon, ts_s)
        start = time.perf_counter()
        u = solver.solve(x[0], u_prev, x_ref, weights)
        timings.append(time.perf_counter() - start)
        fallbacks += int(solver.last_status.used_fallback)
        x = plant.run(x, u.reshape(1, NU), n_sub)
        u_prev = u
        states.append(x[0].copy())
        inputs.append(u)
        refs.append(x_ref[0])
    return ClosedLoopRun(
        times_s=ts_s * np.arange(steps + 1, dtype=np.float64),
        states=np.array(states),
        inputs=np.array(inputs),
        solve_times_s=np.array(timings),
        references=np.array(refs),
        fallbacks=fallbacks,
    )
