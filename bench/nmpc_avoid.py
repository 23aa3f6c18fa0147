"""Benchmark of the avoiding NMPC (issue 13): OpEn (PANOC) against IPOPT on the same problem.

One vehicle flies bench/nmpc.py's smooth scenario (10 m along a straight path at 2 m/s,
240 control steps on the 200 Hz RK4 plant) while 0, 2 or 6 neighbours cross its path on
straight lines at constant speed. Their predicted positions over the horizon are exact
(they do not react), so both solvers face the same sequence of problems; every neighbour's
line passes within 0.3 m of the vehicle's unconstrained path, so each one is active (its
separation rows bind for a while). Separation d = 1 m.

A step's time is the solve and its path check (sitl_sim.nmpc.avoid_solver): the check reuses
the predicted path the vehicle computes for its broadcast anyway, which is not timed.
Reported per neighbour count: median and p99 time per step (the best of ``--repeats`` runs
per step, which filters preemption on a shared machine; ``p99_raw_ms`` over every sample),
the max distance between the OpEn and the converged IPOPT closed-loop paths, the smallest
distance to a neighbour, and the braking fallbacks (solves not converged in the iteration
limits, or whose path cuts a distance; see BENCH_BUDGET_US for the time budget).
``--method`` measures another way of holding the distance than the vehicles' default
(sitl_sim.nmpc.avoid_model: "smooth", "pm", "alm").
Prints a table, then ONE JSON line with the key ``avoidance``.
Run: ``.venv/bin/python bench/nmpc_avoid.py`` (pinned to one core).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from sitl_sim.autopilot.reference import PathReference
from sitl_sim.dynamics.plant import NX, Plant
from sitl_sim.nmpc.avoid_backend import AvoidOpenSolver
from sitl_sim.nmpc.avoid_ipopt import AvoidIpoptSolver
from sitl_sim.nmpc.avoid_model import METHODS, AvoidConfig
from sitl_sim.nmpc.avoid_solver import AvoidingSolver
from sitl_sim.nmpc.neighbours import broadcast_positions

FloatArray = np.ndarray[Any, np.dtype[np.float64]]

PLANT_RATE_HZ = 200.0
START_M = np.array([0.0, 0.0, 1.0])
END_M = np.array([6.0, 8.0, 1.0])
CRUISE_SPEED_MPS = 2.0
STEPS = 240
SEPARATION_M = 1.0
COUNTS = (0, 2, 6)
BENCH_BUDGET_US = 1_000_000
"""The bench's solver gets a 1 s budget instead of the simulator's 20 ms: on a shared machine
a preempted solve would otherwise brake and the path deviation would measure the load, not
the solver (the timings are the same: a solve that converges stops at once)."""
TARGET_MEDIAN_MS = 0.5
TARGET_P99_MS = 1.0
TARGET_PATH_DEVIATION_M = 0.01
# (fraction of the path where it crosses, heading relative to the path in rad, speed m/s,
#  lateral offset of its line from the path m); the first two are the 2-neighbour case
CROSSERS = (
    (0.35, np.pi, 1.0, 0.3),
    (0.6, 0.5 * np.pi, 1.5, -0.2),
    (0.2, -0.5 * np.pi, 1.0, 0.1),
    (0.5, 0.75 * np.pi, 1.2, 0.25),
    (0.75, -0.6 * np.pi, 1.0, -0.1),
    (0.9, np.pi, 0.8, 0.2),
)


@dataclass(frozen=True)
class Crosser:
    """A neighbour on a straight line: at ``point_m`` at time ``time_s``."""

    point_m: FloatArray
    velocity_mps: FloatArray
    time_s: float

    def positions_m(self, times_s: FloatArray) -> FloatArray:
        out: FloatArray = self.point_m + np.outer(times_s - self.time_s, self.velocity_mps)
        return out


def crossers(count: int, reference: PathReference) -> list[Crosser]:
    """The first ``count`` neighbours of CROSSERS, timed to meet the vehicle's reference."""
    along = (END_M - START_M) / np.linalg.norm(END_M - START_M)
    left = np.array([-along[1], along[0], 0.0])
    duration = reference.profile.duration_s
    out = []
    for fraction, heading, speed, offset in CROSSERS[:count]:
        t_meet = fraction * duration
        meet = reference.horizon(t_meet - 0.05, 1, 0.05)[0, 0:3] + offset * left
        c, s = np.cos(heading), np.sin(heading)
        direction = c * along + s * left
        out.append(Crosser(meet, speed * direction, t_meet))
    return out


def fly(
    solver: AvoidingSolver, reference: PathReference, others: list[Crosser]
) -> tuple[FloatArray, FloatArray, float]:
    """Closed loop: states (STEPS + 1, 3), solve times (STEPS,), smallest neighbour gap."""
    cfg = solver.config
    plant = Plant(cfg.plant, PLANT_RATE_HZ)
    n_sub = plant.substeps_for(1.0 / cfg.ts_s)
    x = np.zeros((1, NX))
    x[0, 0:3] = START_M
    u_prev = cfg.u_hover
    solver.reset()
    states, times = [x[0, 0:3].copy()], []
    gap = np.inf
    for k in range(STEPS):
        t_s = k * cfg.ts_s
        stage_t = t_s + cfg.ts_s * np.arange(1, cfg.horizon + 1)
        slots = np.array([c.positions_m(stage_t) for c in others]).reshape(-1, cfg.horizon, 3)
        solver.set_neighbours(slots, SEPARATION_M)
        x_ref = reference.horizon(t_s, cfg.horizon, cfg.ts_s)
        start = time.perf_counter()
        u = solver.solve(x[0], u_prev, x_ref, check=False)
        solved_s = time.perf_counter() - start
        # the vehicle predicts its path for its broadcast anyway; the check reuses it
        path = broadcast_positions(x[0:1], solver.predicted_inputs[None], cfg)[0, 1:]
        start = time.perf_counter()
        u = solver.checked(x[0], u, path)
        times.append(solved_s + time.perf_counter() - start)
        x = plant.run(x, u.reshape(1, 3), n_sub)
        u_prev = u
        states.append(x[0, 0:3].copy())
        for c in others:
            gap = min(
                gap, float(np.linalg.norm(c.positions_m(np.array([t_s + cfg.ts_s]))[0] - x[0, 0:3]))
            )
    return np.array(states), np.array(times), gap


def measure(count: int, repeats: int, config: AvoidConfig | None = None) -> dict[str, float]:
    """Figures of one neighbour count (``config``: the vehicles' solver by default)."""
    reference = PathReference(np.vstack([START_M, END_M]), CRUISE_SPEED_MPS)
    others = crossers(count, reference)
    config = config or AvoidConfig(max_duration_us=BENCH_BUDGET_US)
    oracle, _, oracle_gap = fly(AvoidIpoptSolver(config), reference, others)
    solver = AvoidOpenSolver(config)
    fly(solver, reference, others)  # warm-up
    solver.brakes = 0
    runs = [fly(solver, reference, others) for _ in range(repeats)]
    all_ms = 1e3 * np.array([r[1] for r in runs])
    ms = all_ms.min(axis=0)
    deviation = np.linalg.norm(runs[0][0] - oracle, axis=1)
    return {
        "median_ms": float(np.median(ms)),
        "p99_ms": float(np.percentile(ms, 99)),
        "p99_raw_ms": float(np.percentile(all_ms, 99)),
        "max_path_dev_from_ipopt_m": float(deviation.max()),
        "min_gap_m": float(runs[0][2]),
        "ipopt_min_gap_m": float(oracle_gap),
        "brakes": float(solver.brakes),
    }


def print_table(results: dict[str, dict[str, float]]) -> None:
    print(
        f"{'neighbours':>10} {'median ms':>10} {'p99 ms':>8} {'p99 raw':>8}"
        f" {'max dev vs IPOPT m':>19} {'min gap m':>10} {'IPOPT gap':>10} {'brakes':>7}"
    )
    for count, f in results.items():
        print(
            f"{count:>10} {f['median_ms']:10.3f} {f['p99_ms']:8.3f} {f['p99_raw_ms']:8.3f}"
            f" {f['max_path_dev_from_ipopt_m']:19.2e} {f['min_gap_m']:10.4f}"
            f" {f['ipopt_min_gap_m']:10.4f} {f['brakes']:7.0f}"
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--all-cores", action="store_true", help="do not pin to one core")
    parser.add_argument("--repeats", type=int, default=3, help="closed-loop runs per count")
    parser.add_argument(
        "--method", choices=METHODS, default=AvoidConfig().method,
        help="how the solver holds the distance (default: the vehicles' own; another one is "
        "built the first time, about a minute)",
    )  # fmt: skip
    args = parser.parse_args(argv)
    if not args.all_cores:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    config = AvoidConfig(method=args.method, max_duration_us=BENCH_BUDGET_US)
    results = {str(n): measure(n, args.repeats, config) for n in COUNTS}
    print_table(results)
    six = results[str(COUNTS[-1])]
    met = (
        six["median_ms"] <= TARGET_MEDIAN_MS
        and six["p99_ms"] <= TARGET_P99_MS
        and all(f["max_path_dev_from_ipopt_m"] < TARGET_PATH_DEVIATION_M for f in results.values())
    )
    summary = {
        "bench": "nmpc_avoid",
        "avoidance": results,
        "method": args.method,
        "separation_m": SEPARATION_M,
        "targets_met": met,
        "timing": "per-step best of repeats; p99_raw_ms over all samples",
        "load_average_1min": os.getloadavg()[0],
        "cpu_affinity": sorted(os.sched_getaffinity(0)),
    }
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
