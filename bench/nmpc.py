"""Benchmark of the onboard NMPC: OpEn (PANOC) against the converged IPOPT reference.

Closed loop on the RK4 plant (200 Hz, 10 sub-steps per 50 ms control period), two scenarios:

- ``smooth``: a 10 m flight along a straight path at 2 m/s (trapezoidal speed, 1 m/s^2),
  240 control steps (12 s, the last 5 s hovering at the end point);
- ``step``: from hover at the origin to a hold point 5 m away, 100 steps (5 s).

Prints a table (per backend and scenario: median and p99 solve time per step, RMS tracking
error, max deviation of the closed-loop path from the IPOPT one) and, LAST, one JSON line.
Each scenario is flown ``--repeats`` times (identical paths); a step's time is the best over
the repeats, which filters preemption by other processes on this shared 2-core machine; the
p99 over every raw sample is reported too (``p99_raw_ms``).
The avoiding NMPC of issue 13 follows (bench/nmpc_avoid.py: 0, 2 and 6 neighbours), under
the JSON key ``avoidance`` (skip it with ``--no-avoidance``).
Run: ``/work/venv/bin/python bench/nmpc.py`` (pinned to one core unless ``--all-cores``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any

import numpy as np

from sitl_sim.autopilot.reference import HoldReference, PathReference, Reference
from sitl_sim.dynamics.plant import NX, Plant
from sitl_sim.nmpc import NmpcConfig, make_solver
from sitl_sim.nmpc.closed_loop import ClosedLoopRun, fly

PLANT_RATE_HZ = 200.0
START_M = np.array([0.0, 0.0, 1.0])
SMOOTH_END_M = np.array([6.0, 8.0, 1.0])
STEP_TARGET_M = np.array([5.0, 0.0, 1.0])
CRUISE_SPEED_MPS = 2.0
TARGET_MEDIAN_MS = 0.2
TARGET_P99_MS = 0.5
TARGET_PATH_DEVIATION_M = 0.01


def scenarios() -> dict[str, tuple[Reference, int]]:
    """Name -> (reference, control steps)."""
    path = PathReference(np.vstack([START_M, SMOOTH_END_M]), CRUISE_SPEED_MPS)
    return {"smooth": (path, 240), "step": (HoldReference(STEP_TARGET_M), 100)}


def start_state() -> np.ndarray[Any, np.dtype[np.float64]]:
    x0 = np.zeros(NX)
    x0[0:3] = START_M
    return x0


def run_backend(backend: str, config: NmpcConfig, repeats: int) -> dict[str, list[ClosedLoopRun]]:
    """``repeats`` identical closed-loop runs per scenario (deterministic paths)."""
    runs: dict[str, list[ClosedLoopRun]] = {}
    for name, (reference, steps) in scenarios().items():
        solver = make_solver(config, backend)  # type: ignore[arg-type]
        plant = Plant(config.plant, PLANT_RATE_HZ)
        fly(solver, plant, reference, start_state(), 5)  # warm-up
        runs[name] = []
        for _ in range(repeats):
            solver.reset()
            runs[name].append(fly(solver, plant, reference, start_state(), steps))
    return runs


def figures(runs: list[ClosedLoopRun], oracle: ClosedLoopRun) -> dict[str, float]:
    """Per-step time is the best of the repeats (filters preemption by other processes);
    ``p99_raw_ms`` is over every sample of every repeat."""
    run = runs[0]
    all_ms = 1e3 * np.array([r.solve_times_s for r in runs])
    ms = all_ms.min(axis=0)
    deviation = np.linalg.norm(run.states[:, 0:3] - oracle.states[:, 0:3], axis=1)
    return {
        "median_ms": float(np.median(ms)),
        "p99_ms": float(np.percentile(ms, 99)),
        "p99_raw_ms": float(np.percentile(all_ms, 99)),
        "rms_tracking_m": float(np.sqrt(np.mean(run.tracking_error_m() ** 2))),
        "max_path_dev_from_ipopt_m": float(deviation.max()),
        "final_error_m": float(run.tracking_error_m()[-1]),
        "fallbacks": float(sum(r.fallbacks for r in runs)),
    }


def print_table(results: dict[str, dict[str, dict[str, float]]]) -> None:
    header = f"{'backend':8} {'scenario':8} {'median ms':>10} {'p99 ms':>8} {'p99 raw':>8}"
    header += f" {'RMS m':>8}"
    print(header + f" {'max dev vs IPOPT m':>19} {'final err m':>11}")
    for backend, per_scenario in results.items():
        for name, f in per_scenario.items():
            print(
                f"{backend:8} {name:8} {f['median_ms']:10.3f} {f['p99_ms']:8.3f}"
                f" {f['p99_raw_ms']:8.3f}"
                f" {f['rms_tracking_m']:8.4f} {f['max_path_dev_from_ipopt_m']:19.2e}"
                f" {f['final_error_m']:11.4f}"
            )


def summary(results: dict[str, dict[str, dict[str, float]]]) -> dict[str, Any]:
    open_f, ipopt_f = results["open"], results["ipopt"]
    ratio = {n: ipopt_f[n]["median_ms"] / open_f[n]["median_ms"] for n in open_f}
    met = all(
        f["median_ms"] <= TARGET_MEDIAN_MS
        and f["p99_ms"] <= TARGET_P99_MS
        and f["max_path_dev_from_ipopt_m"] <= TARGET_PATH_DEVIATION_M
        for f in open_f.values()
    )
    return {
        "bench": "nmpc",
        "open": open_f,
        "ipopt": ipopt_f,
        "median_ratio_ipopt_over_open": ratio,
        "targets_met": met,
        "timing": "per-step best of repeats; p99_raw_ms over all samples",
        "cpu_affinity": sorted(os.sched_getaffinity(0)),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--all-cores", action="store_true", help="do not pin to one core")
    parser.add_argument("--repeats", type=int, default=3, help="closed-loop runs per scenario")
    parser.add_argument(
        "--no-avoidance", action="store_true", help="skip the avoiding NMPC (bench/nmpc_avoid.py)"
    )
    args = parser.parse_args(argv)
    if not args.all_cores:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    config = NmpcConfig()
    runs = {b: run_backend(b, config, args.repeats) for b in ("ipopt", "open")}
    results = {
        backend: {name: figures(rs, runs["ipopt"][name][0]) for name, rs in per.items()}
        for backend, per in runs.items()
    }
    results = {"open": results["open"], "ipopt": results["ipopt"]}
    print_table(results)
    line = summary(results)
    if not args.no_avoidance:  # issue 13: the avoiding NMPC with 0, 2 and 6 neighbours
        from nmpc_avoid import COUNTS, measure
        from nmpc_avoid import print_table as print_avoidance

        line["avoidance"] = {str(n): measure(n, args.repeats) for n in COUNTS}
        print_avoidance(line["avoidance"])
    print(json.dumps(line))
    return 0


if __name__ == "__main__":
    sys.exit(main())
