"""Benchmark of planning and assignment (issue 2).

1. The paper scenario (missions/paper_4uav.toml), end to end (world build, D*+ costs, full
   cost matrix, Hungarian assignment, paths with simplification and clearance): median of
   repeats in a warm process, plus the first (cold) call.
2. 100 agents x 100 goals on a generated city-block map of 200 x 200 x 50 = 2e6 voxels,
   lazy exact evaluation (optimal assignment, exact cost for every assigned pair), with the
   working memory (peak RSS above the level before planning, sampled every 2 ms, and the
   tracemalloc peak of Python/numpy allocations) in bytes per voxel.
3. The paper's way on the same map, in the same run: N x N separate pair searches as in
   Algorithm 1 (our A* kernel, one thread), timed on a random sample of pairs and
   extrapolated to all N x N pairs (labelled so).
4. The hard map of issue 14 (:func:`gcs.planning.citymap.generate_tall_city`: tall buildings, poles,
   endpoints anywhere in 3D, half low in the streets), 100 x 100 lazy: in process and as the
   whole ``gcs plan --json`` command in fresh processes (median of ``--cli-repeats``).
5. The paper mission as a fresh ``gcs plan --json`` process (what a command-line user sees).

Each lazy case also reports exact searches, rounds and voxels expanded per exact search.

Prints a table and, LAST, one JSON line. Run: ``.venv/bin/python bench/plan.py``
(after ``python -m gcs.planning.aot_build``; the table says which kernels ran).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np

from gcs.mission.spec import Agent, FlightSpec, Goal, Mission, PlannerSpec, WorldSpec, load_mission
from gcs.planning.assign import solve_assignment
from gcs.planning.citymap import City, generate_city, generate_tall_city, mission_toml
from gcs.planning.costmatrix import lazy_matrix
from gcs.planning.costmodel import cell_costs
from gcs.planning.kernels import backend
from gcs.planning.plan import plan_mission
from gcs.planning.search import astar_pairs, voxel_ids

ROOT = Path(__file__).resolve().parent.parent
TARGET_PAPER_S = 0.050
TARGET_CITY_S = 10.0
TARGET_TALL_CLI_S = 3.0
TARGET_COLD_CLI_S = 1.0
TARGET_BYTES_PER_VOXEL = 64.0


def _rss_bytes() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


class PeakRss:
    """Samples the resident set size in a thread; ``peak`` is the highest value seen."""

    def __init__(self, period_s: float = 0.002) -> None:
        self.period_s = period_s
        self.base = _rss_bytes()
        self.peak = self.base
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            self.peak = max(self.peak, _rss_bytes())
            time.sleep(self.period_s)

    def __enter__(self) -> PeakRss:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, _rss_bytes())


def bench_paper(repeats: int) -> dict[str, Any]:
    mission = load_mission(ROOT / "missions" / "paper_4uav.toml")
    t0 = time.perf_counter()
    first = plan_mission(mission)
    cold = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = plan_mission(mission)
        times.append(time.perf_counter() - t0)
    pairs = [(result.agents[i], result.goals[j]) for i, j in result.assignment.pairs]
    assert first.assignment.pairs == result.assignment.pairs
    return {
        "paper_end_to_end_s": statistics.median(times),
        "paper_first_call_s": cold,
        "paper_total_cost": result.assignment.total_cost,
        "paper_assignment": [f"{a}-{g}" for a, g in pairs],
    }


def city_mission(n: int, seed: int) -> tuple[Mission, Any]:
    city = generate_city((200, 200, 50), 1.0, seed=seed, n_agents=n, n_goals=n)
    spec = WorldSpec((0.0, 0.0, 0.0), (200.0, 200.0, 50.0), 1.0)
    agents = tuple(Agent(f"A{i + 1}", p) for i, p in enumerate(city.starts_m))
    goals = tuple(Goal(f"T{i + 1}", p) for i, p in enumerate(city.goals_m))
    flight = FlightSpec(at_goal="hover")  # goals anywhere in 3D, some stacked in a column
    mission = Mission(ROOT / "bench" / "city.toml", spec, PlannerSpec(), flight, agents, goals)
    return mission, city


def verify_full(mission: Mission, world: Any, lazy_total: float) -> dict[str, Any]:
    """Certificate: the full matrix (one multi-target search per agent) gives the same optimum."""
    t0 = time.perf_counter()
    full = plan_mission(mission, full_matrix=True, world=world)
    return {
        "city_full_matrix_s": time.perf_counter() - t0,
        "city_full_total_cost": full.assignment.total_cost,
        "city_lazy_equals_full": abs(full.assignment.total_cost - lazy_total) <= 1e-9 * lazy_total,
    }


def bench_city(n: int, seed: int, sample: int, verify: bool) -> dict[str, Any]:
    mission, city = city_mission(n, seed)
    world = city.world
    nvox = int(np.prod(world.shape))
    tracemalloc.start()
    with PeakRss() as rss:
        t0 = time.perf_counter()
        result = plan_mission(mission, full_matrix=False, world=world)
        elapsed = time.perf_counter() - t0
    _, traced_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assigned_exact = all(bool(result.cost_exact[i, j]) for i, j in result.assignment.pairs)
    # the paper's way: one search per agent-goal pair (Algorithm 1), sampled and extrapolated
    cost = cell_costs(world.occupancy, mission.planner)
    rng = np.random.default_rng(seed + 1)
    rows, cols = rng.integers(0, n, sample), rng.integers(0, n, sample)
    starts = np.array([world.voxel_of(a.start_m) for a in mission.agents])
    goals = np.array([world.voxel_of(g.position_m) for g in mission.goals])
    src = voxel_ids(world.shape, starts[rows])
    dst = voxel_ids(world.shape, goals[cols])
    t0 = time.perf_counter()
    astar_pairs(cost, src, dst, threads=1)
    per_pair = (time.perf_counter() - t0) / sample
    occupied = float(np.mean(world.occupancy == 1))
    extra = verify_full(mission, world, result.assignment.total_cost) if verify else {}
    extra |= {f"city_{k}": v for k, v in search_stats(mission, world).items()}
    return extra | {
        "city_voxels": nvox,
        "city_occupied_fraction": occupied,
        "city_agents": n,
        "city_goals": n,
        "city_lazy_s": elapsed,
        "city_timings_s": result.timings_s,
        "city_exact_pairs": int(result.cost_exact.sum()),
        "city_assigned_pairs_exact": assigned_exact,
        "city_total_cost": result.assignment.total_cost,
        "city_bytes_per_voxel_rss": (rss.peak - rss.base) / nvox,
        "city_bytes_per_voxel_traced": traced_peak / nvox,
        "paper_way_sample_pairs": sample,
        "paper_way_per_pair_s": per_pair,
        "paper_way_extrapolated_s": per_pair * n * n,
    }


def search_stats(mission: Mission, world: Any) -> dict[str, Any]:
    """Exact searches and voxels expanded by the lazy matrix of a mission (re-run for the count)."""
    cost = cell_costs(world.occupancy, mission.planner)
    starts = np.array([world.voxel_of(a.start_m) for a in mission.agents])
    goals = np.array([world.voxel_of(g.position_m) for g in mission.goals])
    matrix, _ = lazy_matrix(cost, starts, goals, solve_assignment)
    return {
        "searches": matrix.searches,
        "rounds": matrix.rounds,
        "expanded": matrix.expanded,
        "expanded_per_search": matrix.expanded / max(1, matrix.searches),
    }


def cli_plan(path: Path, repeats: int) -> dict[str, Any]:
    """``gcs plan PATH --json`` in fresh processes: median wall and median timings_s.total."""
    walls, totals, cpus = [], [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), _children_cpu_s()
        done = subprocess.run(
            [sys.executable, "-m", "gcs", "plan", str(path), "--json"],
            capture_output=True,
            text=True,
            check=True,
        )
        walls.append(time.perf_counter() - t0)
        cpus.append(_children_cpu_s() - c0)
        totals.append(json.loads(done.stdout)["timings_s"]["total"])
    return {
        "wall_s": statistics.median(walls),
        "total_s": statistics.median(totals),
        "cpu_s": statistics.median(cpus),
    }


def _children_cpu_s() -> float:
    """CPU seconds (user + system) of finished child processes: robust on a busy machine."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def tall_mission(city: City, path: Path) -> Mission:
    """The tall city as a mission (goals hover: many are above roofs and edges)."""
    spec = WorldSpec((0.0, 0.0, 0.0), (80.0, 80.0, 20.0), city.world.resolution_m)
    agents = tuple(Agent(f"A{i + 1}", p) for i, p in enumerate(city.starts_m))
    goals = tuple(Goal(f"T{i + 1}", p) for i, p in enumerate(city.goals_m))
    flight = FlightSpec(at_goal="hover")
    return Mission(path, spec, PlannerSpec(), flight, agents, goals)


def bench_tall(n: int, seed: int, repeats: int, verify: bool) -> dict[str, Any]:
    """The hard map of issue 14: in-process lazy planning and the whole ``gcs plan`` command."""
    city = generate_tall_city(seed=seed, n_agents=n, n_goals=n)
    nvox = int(np.prod(city.world.shape))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "tall.toml"
        path.write_text(mission_toml(city, "tall", "hover"), encoding="utf-8")
        mission = tall_mission(city, path)
        times, result = [], None
        with PeakRss() as rss:
            for _ in range(repeats):
                t0 = time.perf_counter()
                result = plan_mission(mission, full_matrix=False, world=city.world)
                times.append(time.perf_counter() - t0)
        assert result is not None
        cli = cli_plan(path, repeats)
    out = {
        "tall_voxels": nvox,
        "tall_occupied_fraction": float(np.mean(city.world.occupancy == 1)),
        "tall_lazy_s": statistics.median(times),
        "tall_timings_s": result.timings_s,
        "tall_total_cost": result.assignment.total_cost,
        "tall_assigned_pairs_exact": all(
            bool(result.cost_exact[i, j]) for i, j in result.assignment.pairs
        ),
        "tall_bytes_per_voxel_rss": (rss.peak - rss.base) / nvox,
        "tall_cli_wall_s": cli["wall_s"],
        "tall_cli_total_s": cli["total_s"],
        "tall_cli_cpu_s": cli["cpu_s"],
    }
    out.update({f"tall_{k}": v for k, v in search_stats(mission, city.world).items()})
    if verify:
        full = verify_full(mission, city.world, result.assignment.total_cost)
        out.update({k.replace("city_", "tall_"): v for k, v in full.items()})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=30, help="paper scenario repeats")
    ap.add_argument("--agents", type=int, default=100, help="agents = goals on the city map")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sample", type=int, default=100, help="pairs timed for the paper's way")
    ap.add_argument(
        "--verify-full", action="store_true", help="also compute the full matrix (about a minute)"
    )
    ap.add_argument("--cli-repeats", type=int, default=3, help="fresh gcs plan processes")
    args = ap.parse_args()
    out = bench_paper(args.repeats)
    out["kernels"] = backend()  # aot: python -m gcs.planning.aot_build was run; jit: numba
    cold = cli_plan(ROOT / "missions" / "paper_4uav.toml", args.cli_repeats)
    out["paper_cli_wall_s"], out["paper_cli_total_s"] = cold["wall_s"], cold["total_s"]
    out["paper_cli_cpu_s"] = cold["cpu_s"]
    out.update(bench_city(args.agents, args.seed, args.sample, args.verify_full))
    out.update(bench_tall(args.agents, args.seed, args.cli_repeats, args.verify_full))
    out["targets"] = {
        "paper_end_to_end_s": TARGET_PAPER_S,
        "paper_cli_total_s": TARGET_PAPER_S,
        "paper_cli_wall_s": TARGET_COLD_CLI_S,
        "city_lazy_s": TARGET_CITY_S,
        "tall_cli_wall_s": TARGET_TALL_CLI_S,
        "bytes_per_voxel": TARGET_BYTES_PER_VOXEL,
    }
    out["met"] = {
        "paper": out["paper_end_to_end_s"] < TARGET_PAPER_S,
        "paper_cold": out["paper_cli_total_s"] < TARGET_PAPER_S
        and out["paper_cli_wall_s"] < TARGET_COLD_CLI_S,
        "city": out["city_lazy_s"] < TARGET_CITY_S and out["city_assigned_pairs_exact"],
        "tall": out["tall_cli_wall_s"] < TARGET_TALL_CLI_S and out["tall_assigned_pairs_exact"],
        "memory": max(out["city_bytes_per_voxel_rss"], out["tall_bytes_per_voxel_rss"])
        < TARGET_BYTES_PER_VOXEL,
    }
    _table(out)
    print(json.dumps(out))


def _table(o: dict[str, Any]) -> None:
    n = o["city_agents"]
    rows = [
        (
            "paper scenario, end to end (median, warm)",
            f"{o['paper_end_to_end_s'] * 1e3:.1f} ms",
            "< 50 ms",
        ),
        ("paper scenario, first call (cold caches)", f"{o['paper_first_call_s'] * 1e3:.1f} ms", ""),
        (
            "paper: gcs plan --json, fresh process (median)",
            f"{o['paper_cli_wall_s']:.2f} s wall, total {o['paper_cli_total_s'] * 1e3:.0f} ms",
            f"< 1 s, < 50 ms; {o['paper_cli_cpu_s']:.2f} s CPU; {o['kernels']} kernels",
        ),
        (
            "paper assignment / total cost",
            f"{' '.join(o['paper_assignment'])} / {o['paper_total_cost']:.4f}",
            "",
        ),
        (
            f"city {o['city_voxels']:.2e} voxels "
            f"({100 * o['city_occupied_fraction']:.1f} % occ.), {n}x{n} lazy exact",
            f"{o['city_lazy_s']:.2f} s",
            "< 10 s",
        ),
        (
            "  exact pairs searched / all assigned exact",
            f"{o['city_exact_pairs']} / {o['city_assigned_pairs_exact']}",
            "",
        ),
        ("  stages", " ".join(f"{k} {v:.2f}" for k, v in o["city_timings_s"].items()), ""),
        (
            "  exact searches / rounds / voxels expanded per search",
            f"{o['city_searches']} / {o['city_rounds']} / {o['city_expanded_per_search']:.0f}",
            "",
        ),
        (
            "  working memory, peak RSS above start",
            f"{o['city_bytes_per_voxel_rss']:.1f} B/voxel",
            "< 64",
        ),
        (
            "  working memory, tracemalloc peak",
            f"{o['city_bytes_per_voxel_traced']:.1f} B/voxel",
            "",
        ),
        (
            f"paper's way: {n}x{n} pair searches "
            f"(EXTRAPOLATED from {o['paper_way_sample_pairs']} timed)",
            f"{o['paper_way_extrapolated_s']:.1f} s",
            f"{o['paper_way_per_pair_s'] * 1e3:.1f} ms/pair, 1 thread",
        ),
    ]
    rows += [
        (
            f"tall city {o['tall_voxels']:.2e} voxels "
            f"({100 * o['tall_occupied_fraction']:.1f} % occ.), {n}x{n} lazy, in process",
            f"{o['tall_lazy_s']:.2f} s",
            "",
        ),
        (
            "  gcs plan --json, whole command (median)",
            f"{o['tall_cli_wall_s']:.2f} s wall",
            f"< 3 s; total {o['tall_cli_total_s']:.2f} s; {o['tall_cli_cpu_s']:.2f} s CPU",
        ),
        ("  stages", " ".join(f"{k} {v:.2f}" for k, v in o["tall_timings_s"].items()), ""),
        (
            "  exact searches / rounds / voxels expanded per search",
            f"{o['tall_searches']} / {o['tall_rounds']} / {o['tall_expanded_per_search']:.0f}",
            "",
        ),
        (
            "  working memory, peak RSS above start",
            f"{o['tall_bytes_per_voxel_rss']:.1f} B/voxel",
            "< 64",
        ),
    ]
    if "tall_full_matrix_s" in o:
        rows.append(
            (
                f"  check: full {n}x{n} matrix, same optimum",
                f"{o['tall_full_matrix_s']:.1f} s / {o['tall_lazy_equals_full']}",
                f"total {o['tall_full_total_cost']:.4f}",
            )
        )
    if "city_full_matrix_s" in o:
        rows.append(
            (
                f"  check: full {n}x{n} matrix, same optimum",
                f"{o['city_full_matrix_s']:.1f} s / {o['city_lazy_equals_full']}",
                f"total {o['city_full_total_cost']:.4f}",
            )
        )
    w = max(len(r[0]) for r in rows)
    for name, value, note in rows:
        print(f"{name:<{w}}  {value:<28} {note}")


if __name__ == "__main__":
    main()
