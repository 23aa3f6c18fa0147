"""Wall time to start a sitl_sim.Fleet and see every vehicle heartbeat, and to stop it.

For each repeat: ``Fleet(vehicles=N, speed=10).start()`` from the call until it returns
(every vehicle's HEARTBEAT seen on the ground-station port and its ground truth received),
once with ``wait_armable=False`` (heartbeats only) and once with the default
``wait_armable=True`` (also SYS_STATUS says it can arm: the NMPC solver is loaded); then
``stop()`` until no process of the simulator is left. Target (issue 7): a 4-vehicle fleet
heartbeating in under 3 s. Prints a table and, last, one JSON line with the median and max
per figure. Usage: python bench/fleet_start.py [--vehicles 4] [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import sitl_sim

TARGET_S = 3.0


def one_run(n: int, armable: bool) -> tuple[float, float]:
    """(start seconds, stop seconds) of one fleet."""
    started = time.perf_counter()
    fleet = sitl_sim.Fleet(vehicles=n, speed=10, wait_armable=armable).start()
    start_s = time.perf_counter() - started
    assert len(fleet.vehicles) == n
    stopping = time.perf_counter()
    fleet.stop()
    stop_s = time.perf_counter() - stopping
    assert fleet.process_ids() == [], "a simulator process was left behind"
    return start_s, stop_s


def stats(values: list[float]) -> dict[str, float]:
    return {"median": round(statistics.median(values), 3), "max": round(max(values), 3)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    one_run(args.vehicles, False)  # warm-up: solver cache, page cache
    runs: dict[str, list[float]] = {"heartbeats_s": [], "armable_s": [], "stop_s": []}
    print(f"{'run':>4} {'heartbeats s':>13} {'armable s':>10} {'stop s':>8}")
    for k in range(args.repeats):
        hb, stop1 = one_run(args.vehicles, False)
        ready, stop2 = one_run(args.vehicles, True)
        runs["heartbeats_s"].append(hb)
        runs["armable_s"].append(ready)
        runs["stop_s"] += [stop1, stop2]
        print(f"{k:>4} {hb:>13.3f} {ready:>10.3f} {max(stop1, stop2):>8.3f}")
    summary = {name: stats(values) for name, values in runs.items()}
    summary.update(
        vehicles=args.vehicles,
        repeats=args.repeats,
        target_s=TARGET_S,
        meets_target=summary["heartbeats_s"]["max"] < TARGET_S,
    )
    print(f"median / max: {summary}")
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
