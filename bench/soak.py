"""Soak: a fleet flies round after round of random goals on the city-block map (accelerated),
with live re-assignment on, until a simulated duration has passed.

Each round draws a random goal per vehicle (free voxel centres, seeded), plans from where the
vehicles stand (D*+ and the Hungarian method, exact matrix up to 400 pairs), uploads, flies
and lands. Memory of the ground station (this process alone) and of the simulator (its
process tree) is sampled every few seconds. Prints progress to stderr and, last, one JSON
line: missions completed / failed, upload retries, re-assignments, rounds, simulated and wall
time, RSS samples over time, their peaks (MB) and their growth over the second half of the
simulated time (after the warm-up: least-squares slope, MB per simulated minute). No faults
are injected unless asked with --sim-arg (the fault tests in tests/ cover re-assignment).

    /work/venv/bin/python bench/soak.py --duration-s 1800 --speed 20
    /work/venv/bin/python bench/soak.py --duration-s 600 --sim-arg=--link-loss --sim-arg=0.2

Memory: the ground station keeps only a window of each vehicle's newest track samples
(gcs.link.vehicle_state.TRACK_WINDOW); whole tracks are in the .tlogs.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
import tracemalloc
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gcs.core import events as ev  # noqa: E402
from gcs.core.fleet import FleetCore  # noqa: E402
from gcs.errors import GcsError  # noqa: E402
from gcs.link.heartbeat import gcs_heartbeats  # noqa: E402
from gcs.mission.spec import Goal, Mission, load_mission  # noqa: E402
from gcs.planning.plan import plan_mission  # noqa: E402
from gcs.planning.world import OCCUPIED, VoxelWorld  # noqa: E402
from gcs.run.sim_launcher import SimProcess  # noqa: E402


def rss_mb(pid: int, *, descendants: bool = True) -> float:
    """Resident memory of a process (and all its descendants unless told not to), MB."""
    total, todo = 0.0, [pid]
    while todo:
        p = todo.pop()
        try:
            for line in Path(f"/proc/{p}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    total += int(line.split()[1]) / 1024.0
            if not descendants:
                break
            for task in Path(f"/proc/{p}/task").iterdir():
                kids = (task / "children").read_text().split()
                todo += [int(k) for k in kids]
        except OSError:
            continue
    return total


WARM_UP_FRACTION = 0.5
"""Memory growth is judged over the second half of the simulated time (the first rounds
compile the planner's numba kernels and fill caches and allocator pools)."""


def growth(samples: list[dict[str, float]], key: str) -> dict[str, float]:
    """Memory after warm-up: first and last MB, and the least-squares slope in MB per
    simulated minute (flat: a slope near 0)."""
    end_s = max((s["t_sim_s"] for s in samples), default=0.0)
    warm = [s for s in samples if s["t_sim_s"] >= WARM_UP_FRACTION * end_s]
    if len(warm) < 3:
        return {}
    t = np.array([s["t_sim_s"] for s in warm]) / 60.0
    mb = np.array([s[key] for s in warm])
    slope = float(np.polyfit(t, mb, 1)[0]) if np.ptp(t) > 0 else 0.0
    return {"first_mb": float(mb[0]), "last_mb": float(mb[-1]), "mb_per_sim_min": round(slope, 4)}


def random_goals(world: VoxelWorld, n: int, rng: np.random.Generator, round_: int) -> list[Goal]:
    """n free voxel centres 2 to 4 m up, over open ground (each vehicle lands at its goal:
    no roof below it) with free columns around (clear of walls)."""
    occ = world.occupancy == OCCUPIED
    nz = occ.shape[2]
    z_lo = int(np.clip(round(2.0 / world.resolution_m), 1, nz - 2))
    z_hi = int(np.clip(round(4.0 / world.resolution_m), z_lo + 1, nz - 1))
    walls = occ[:, :, occ.mean(axis=(0, 1)) < 0.9]  # without floor / ceiling layers
    column = walls.any(axis=2)
    open_xy = ~column[1:-1, 1:-1]
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            open_xy &= ~column[1 + dx : column.shape[0] - 1 + dx, 1 + dy : column.shape[1] - 1 + dy]
    xy = np.argwhere(open_xy) + 1
    picks = rng.choice(len(xy), size=n, replace=False)
    cells = np.array([[*xy[i], rng.integers(z_lo, z_hi)] for i in picks], dtype=np.int64)
    centres = world.centres_m(cells)
    return [Goal(f"R{round_}G{i}", tuple(float(v) for v in c)) for i, c in enumerate(centres)]  # type: ignore[arg-type]


def spread_starts(mission_path: Path, out_dir: Path) -> Path:
    """A copy of the mission whose launch pads all have distinct (x, y): a pad stacked over
    another (the city generator can pick two voxels of one column) is moved to the nearest
    street-level cell of the same height clear of walls and other pads."""
    import re

    base = load_mission(mission_path)
    world = VoxelWorld.from_spec(base.world)
    occ = world.occupancy == OCCUPIED
    taken: set[tuple[int, int]] = set()
    new_starts = []
    for a in base.agents:
        i, j, k = (int(v) for v in world.voxel_of(a.start_m))
        if (i, j) in taken:  # the nearest open cell 2 cells from every pad, off the border
            nx, ny = occ.shape[0], occ.shape[1]
            cand = [(abs(x - i) + abs(y - j), x, y) for x in range(2, nx - 2)
                    for y in range(2, ny - 2)
                    if not occ[x - 1 : x + 2, y - 1 : y + 2, : k + 1].any()
                    and all(max(abs(x - u), abs(y - v)) > 2 for u, v in taken)]  # fmt: skip
            _d, i, j = min(cand)
        taken.add((i, j))
        c = world.centres_m(np.array([[i, j, k]], dtype=np.int64))[0]
        new_starts.append(f"start_m = [{c[0]:.2f}, {c[1]:.2f}, {a.start_m[2]:.2f}]")
    it = iter(new_starts)
    text = re.sub(r"^start_m = \[.*\]$", lambda _m: next(it), mission_path.read_text(),
                  flags=re.M)  # fmt: skip
    out = out_dir / mission_path.name
    out.write_text(text)
    return out


def one_round(
    base: Mission, core_prev: FleetCore | None, link: object, goals: list[Goal], bus: ev.EventBus
) -> FleetCore:
    """A fleet core for this round's goals, starting from where each vehicle stands."""
    starts: dict[str, tuple[float, float, float]] = {}
    if core_prev is not None:
        for aid, run in core_prev.runs.items():
            p = core_prev.require_link().snapshot(run.sysid).p_world_m
            if p is not None:
                lo, hi = base.world.bounds_min_m, base.world.bounds_max_m
                q = [min(max(v, lo[n] + 0.05), hi[n] - 0.05) for n, v in enumerate(p)]
                starts[aid] = (q[0], q[1], q[2])
    agents = tuple(replace(a, start_m=starts.get(a.id, a.start_m)) for a in base.agents)
    mission = replace(base, agents=agents, goals=tuple(goals))
    core = FleetCore(mission, bus)
    core.link = link  # type: ignore[assignment]
    pairs = len(agents) * len(goals)
    plan = plan_mission(mission, full_matrix=pairs <= 400, world=core.world(), allow_partial=True)
    core.set_plan(plan)
    return core


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--mission", type=Path, default=ROOT / "missions" / "city_16uav.toml")
    ap.add_argument("--duration-s", type=float, default=1800.0, help="simulated seconds")
    ap.add_argument("--speed", type=float, default=20.0, help="simulation speed-up")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument(
        "--port-offset", type=int, default=None, help="port offset K (default: a free block)"
    )
    ap.add_argument("--sample-s", type=float, default=5.0, help="RSS sampling period, wall s")
    ap.add_argument("--log-dir", type=Path, help="keep the simulator's logs and tlogs here")
    ap.add_argument(
        "--tracemalloc", action="store_true",
        help="print the Python allocations that grew most from round 3 to the end (slower)",
    )  # fmt: skip
    ap.add_argument(
        "--sim-arg", action="append", default=[], metavar="ARG",
        help="extra sitl-sim argument (repeatable), e.g. --sim-arg=--link-loss --sim-arg=0.1",
    )  # fmt: skip
    args = ap.parse_args()
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(1))  # stop the simulator on SIGTERM too
    spread_dir = Path(tempfile.mkdtemp(prefix="soak-mission-"))
    base = load_mission(spread_starts(args.mission, spread_dir))
    rng = np.random.default_rng(args.seed)
    counts = {
        "completed": 0,
        "failed": 0,
        "retries": 0,
        "reassign": 0,
        "rounds": 0,
        "crashed": 0,
        "round_errors": 0,
    }
    bus = ev.EventBus()

    def on_event(e: ev.Event) -> None:
        if isinstance(e, ev.MissionUploaded):
            counts["retries"] += e.retries
        elif isinstance(e, ev.Reassigned):
            counts["reassign"] += 1
        elif isinstance(e, ev.Alert):
            print(f"  warning: {e.message}", file=sys.stderr)
        elif isinstance(e, ev.StatusText) and e.severity <= 2:
            print(f"  sysid {e.sysid}: {e.text}", file=sys.stderr)
        elif isinstance(e, ev.VehicleCrashed):
            counts["crashed"] += 1

    bus.subscribe(on_event)
    samples: list[dict[str, float]] = []
    stop = threading.Event()
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory() as scratch:
        tmp = args.log_dir or Path(scratch)
        sim = SimProcess(base.path, speed=args.speed, port_offset=args.port_offset,
                         log_dir=Path(tmp), extra_args=args.sim_arg).start()  # fmt: skip

        first = FleetCore(base, bus)

        def sim_now() -> float:
            link = first.link
            if link is None:
                return 0.0
            last = [link.vehicle(s).latest_sample() for s in link.sysids()]
            return max((t.t_boot_s for t in last if t is not None), default=0.0)

        def sampler() -> None:
            while not stop.is_set():
                samples.append({"t_wall_s": round(time.monotonic() - t0, 1),
                                "t_sim_s": round(sim_now(), 1),
                                "gcs_mb": round(rss_mb(os.getpid(), descendants=False), 1),
                                "sim_mb": round(rss_mb(sim.pid or 0), 1)})  # fmt: skip
                if len(samples) % 6 == 0:
                    print(f"  {samples[-1]}", file=sys.stderr)
                stop.wait(args.sample_s)

        threading.Thread(target=sampler, daemon=True).start()
        beats = contextlib.ExitStack()
        try:
            first.connect(sim.urls, 300.0,
                          poll=sim.check_alive)  # fmt: skip
            # the kept simulator lands on data-link loss: heartbeat even through long uploads
            beats.enter_context(gcs_heartbeats(lambda: first.link))
            link, core, sim_t = first.link, None, 0.0
            world = first.world()
            while sim_t < args.duration_s:
                counts["rounds"] += 1
                if args.tracemalloc and counts["rounds"] == 3:
                    tracemalloc.start(8)
                    first_snapshot = tracemalloc.take_snapshot()
                goals = random_goals(world, len(base.agents), rng, counts["rounds"])
                core = one_round(base, core, link, goals, bus)
                limit = 600.0 / args.speed + 120.0
                try:
                    core.upload()
                    core.go()
                    _ok, reason = core.fly_until_done(limit, reassign=True)
                except GcsError as exc:  # counted as failed missions; land and go on
                    reason = f"round failed: {exc}"
                    print(f"  {reason}", file=sys.stderr)
                    counts["round_errors"] += 1
                    core.land_all()
                    core.wait(core.all_landed, limit)
                for aid, r in core.runs.items():
                    if r.assigned and not (r.goal_reached and r.landed):
                        snap = core.require_link().snapshot(r.sysid)
                        print(f"  {aid}: {reason}; mode {snap.mode}, {r.distance_to_go:.1f} m "
                              f"to go, reached {r.goal_reached}, landed {r.landed}, lost "
                              f"{r.lost}, crashed {r.crashed}, at {snap.p_world_m}",
                              file=sys.stderr)  # fmt: skip
                ok = sum(r.goal_reached and r.landed for r in core.assigned_runs())
                counts["completed"] += ok
                counts["failed"] += len(core.assigned_runs()) - ok
                boots = [r.last_boot_s for r in core.runs.values() if r.last_boot_s is not None]
                sim_t = max(boots) if boots else sim_t
                wall = time.monotonic() - t0
                n = len(core.assigned_runs())
                line = (
                    f"round {counts['rounds']}: {ok}/{n} done, sim {sim_t:.0f} s, wall {wall:.0f} s"
                )
                print(line, file=sys.stderr)
        finally:
            stop.set()
            beats.close()
            first.close()
            sim.stop()
            shutil.rmtree(spread_dir, ignore_errors=True)
    peak = {k: max((s[k] for s in samples), default=0.0) for k in ("gcs_mb", "sim_mb")}
    result = {
        "missions_completed": counts["completed"], "missions_failed": counts["failed"],
        "rounds": counts["rounds"], "upload_retries": counts["retries"],
        "reassignments": counts["reassign"], "crashes": counts["crashed"],
        "round_errors": counts["round_errors"],
        "sim_time_s": round(sim_t, 1),
        "wall_s": round(time.monotonic() - t0, 1), "speed": args.speed,
        "peak_rss_mb": peak,
        "growth_after_warm_up": {k: growth(samples, k) for k in ("gcs_mb", "sim_mb")},
        "rss_samples": samples,
    }  # fmt: skip
    if args.tracemalloc and tracemalloc.is_tracing():
        grown = tracemalloc.take_snapshot().compare_to(first_snapshot, "lineno")
        for stat in grown[:12]:
            print(f"  grew: {stat}", file=sys.stderr)
    print(json.dumps(result))
    return 0 if counts["failed"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
