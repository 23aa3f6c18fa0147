"""Benchmark of strategic deconfliction (issue 11): seeded random scenarios, prediction only.

Scenario classes (4 to 32 vehicles each, several seeds):

- ``rooms``: an open 24 m x 24 m room with a few random pillars; pads on one side, goals
  anywhere (pads ``PAD_STEP_M`` apart, goals at least ``GOAL_GAP_M`` apart);
- ``doors``: the room split by a wall with one 2 m door; everybody crosses it;
- ``corridors``: two rooms joined by a 2 m corridor, half the fleet going each way;
- ``city``: the seeded city-block map of :mod:`gcs.planning.citymap` (60 x 60 x 15 m), goals in the
  air (``at_goal = "hover"``).

For each scenario it plans the mission (D*+, assignment, paths) and deconflicts it; it
reports per class the conflicts before (the bare D*+ plan) and after, the predicted minimum
separation, the makespan overhead against the unconstrained plan, and the time
deconfliction took. With ``--fly-max N`` every resolved scenario of at most N vehicles is
also flown by ``gcs fly`` on sitl-sim, in wind, gusts and position noise (seeded per
scenario), and the flown minimum separation (between reported centres) and any contact
(a crashed vehicle) are counted. Prints a table and, LAST, one JSON line.
Run: ``.venv/bin/python bench/deconflict.py [--seeds K] [--sizes 4,8,16,32] [--fly-max 8]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gcs.errors import GcsError  # noqa: E402
from gcs.mission.box_toml import box_mission_toml  # noqa: E402
from gcs.mission.spec import load_mission  # noqa: E402
from gcs.planning.citymap import generate_city, mission_toml  # noqa: E402
from gcs.planning.plan import plan_mission  # noqa: E402

Box = tuple[tuple[float, float, float], tuple[float, float, float]]
HALF_M = 12.0
"""Half the side of the indoor rooms, m."""
PAD_STEP_M = 1.3
"""Spacing of the launch pads, m: ``separation_m`` (1 m) plus the position error budget. Two
pads exactly ``separation_m`` apart leave none: while one vehicle climbs off its pad next to
the other, the error of both reported positions (``gps_noise_m`` 0.05 m per axis, drifting
for seconds) and the take-off's drift in the wind put the measured distance under
``separation_m - 0.05`` in most flights, whatever the schedule."""
GOAL_GAP_M = 1.5
"""Least horizontal distance between two goals, m: the separation, the error budget and a
landing's 0.1 m offset from its point."""


def _toml(name: str, boxes: list[Box], starts: list[Any], goals: list[Any], half_x: float) -> str:
    """One indoor scenario's mission text (the writer the tests use too)."""
    return box_mission_toml(
        name,
        ((-half_x, -HALF_M, -1.0), (half_x, HALF_M, 2.2)),
        boxes,
        [(round(float(s[0]), 2), round(float(s[1]), 2), 0.0) for s in starts],
        [tuple(round(float(v), 2) for v in g) for g in goals],
    )


def _spread(
    rng: np.random.Generator, n: int, lo: Any, hi: Any, gap_m: float, keep_off: list[Box] = ()
) -> list[Any]:
    """n points drawn in the box [lo, hi] at least gap_m apart horizontally (their landing
    points too) and 0.8 m off the given pillars, by rejection sampling."""
    pts: list[Any] = []
    for _ in range(20000):
        if len(pts) == n:
            break
        p = rng.uniform(lo, hi)
        off = all(
            p[0] < b_lo[0] - 0.8
            or p[0] > b_hi[0] + 0.8
            or p[1] < b_lo[1] - 0.8
            or p[1] > b_hi[1] + 0.8
            for b_lo, b_hi in keep_off
        )
        if off and all(np.linalg.norm(p[:2] - q[:2]) >= gap_m for q in pts):
            pts.append(p)
    if len(pts) < n:
        raise GcsError("could not place the endpoints")
    return pts


def _pads(n: int, x_m: float, rows: int = 2) -> list[Any]:
    """Launch pads PAD_STEP_M apart in rows facing +x (or -x for x_m > 0)."""
    per_row = int(np.ceil(n / rows))
    step = -PAD_STEP_M if x_m > 0 else PAD_STEP_M
    y0 = -PAD_STEP_M * (per_row - 1) / 2.0
    return [(x_m + step * (k // per_row), y0 + PAD_STEP_M * (k % per_row), 0.0) for k in range(n)]


def scenario(kind: str, n: int, seed: int) -> str:
    """A mission file's text for one scenario."""
    rng = np.random.default_rng(1000 * seed + n)
    name = f"{kind}_{n}_{seed}"
    if kind == "city":
        city = generate_city((60, 60, 15), 1.0, seed=seed, n_agents=n, n_goals=n)
        return mission_toml(city, name, at_goal="hover")
    if kind == "rooms":
        boxes: list[Box] = []
        for _ in range(4):
            cx, cy = (round(float(v) / 0.4) * 0.4 for v in rng.uniform(-6.0, 8.0, size=2))
            boxes.append(((cx, cy, -1.0), (cx + 1.2, cy + 1.2, 2.2)))
        goals = _spread(rng, n, (-2.0, -10.0, 0.4), (10.0, 10.0, 1.6), GOAL_GAP_M, boxes)
        return _toml(name, boxes, _pads(n, -10.0), goals, HALF_M)
    if kind == "doors":
        y = round(float(rng.uniform(-6.0, 6.0)) / 0.4) * 0.4
        wall = [
            ((-0.2, -HALF_M, -1.0), (0.2, y - 1.0, 2.2)),
            ((-0.2, y + 1.0, -1.0), (0.2, HALF_M, 2.2)),
        ]
        goals = _spread(rng, n, (3.0, -10.0, 0.4), (10.0, 10.0, 1.6), GOAL_GAP_M)
        return _toml(name, wall, _pads(n, -10.0), goals, HALF_M)
    # corridors: two rooms (x < -4 and x > 4) joined by a corridor y in [-1, 1]
    walls = [((-4.0, -HALF_M, -1.0), (4.0, -1.0, 2.2)), ((-4.0, 1.0, -1.0), (4.0, HALF_M, 2.2))]
    west, east = n // 2, n - n // 2
    starts = _pads(west, -10.0) + _pads(east, 10.0)
    goals = _spread(rng, east, (-10.0, -10.0, 0.4), (-6.0, 10.0, 1.6), GOAL_GAP_M) + _spread(
        rng, west, (6.0, -10.0, 0.4), (10.0, 10.0, 1.6), GOAL_GAP_M
    )
    return _toml(name, walls, starts, goals, 14.0)


def run_one(kind: str, n: int, seed: int, folder: Path) -> dict[str, Any] | None:
    path = folder / f"{kind}_{n}_{seed}.toml"
    try:
        path.write_text(scenario(kind, n, seed))
        mission = load_mission(path)
        plan = plan_mission(mission, full_matrix=n * n <= 400)
    except GcsError as exc:
        print(f"  skipped {path.stem}: {exc}", file=sys.stderr)
        return None
    dec = plan.deconfliction
    assert dec is not None
    overhead = dec.makespan_s / dec.makespan_unconstrained_s - 1.0 if dec.makespan_s else 0.0
    return {
        "class": kind,
        "vehicles": n,
        "seed": seed,
        "conflicts_before": len(dec.conflicts_before),
        "conflicts_after": len(dec.unresolved),
        "predicted_min_separation_m": dec.predicted_min_separation_m,
        "makespan_overhead": overhead,
        "deconfliction_s": dec.elapsed_s,
        "deconfliction_cpu_s": dec.cpu_s,
        "replanned": sum(1 for c in dec.changes if c.replanned),
    }


SIM_TABLE = """
[sim]
wind_mps = [{wx:.2f}, {wy:.2f}, 0.0]
gust_mps = 0.3
gps_noise_m = 0.05
seed = {seed}
"""


def fly_one(row: dict[str, Any], folder: Path, speed: float) -> None:
    """Fly a planned scenario in wind and noise; adds the flown separation and contacts."""
    path = folder / f"{row['class']}_{row['vehicles']}_{row['seed']}.toml"
    rng = np.random.default_rng(1000 + row["seed"])
    wx, wy = rng.uniform(-1.0, 1.0, 2)
    path.write_text(path.read_text() + SIM_TABLE.format(wx=wx, wy=wy, seed=row["seed"]))
    out = folder / f"run_{path.stem}"
    # --timeout: a wall-clock limit, not the mission's 300 s / speed (a loaded machine steps
    # the vehicles slower than the speed asked; the schedule lives in simulated time)
    cmd = [sys.executable, "-m", "gcs", "fly", str(path), "--speed", str(speed),
           "--timeout", "600", "--out", str(out)]  # fmt: skip
    wall_s = time.monotonic()
    try:
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900)
    except subprocess.TimeoutExpired:
        row["flown"] = {"exit": None, "error": "gcs fly did not end within 900 s"}
        return
    wall_s = time.monotonic() - wall_s
    report_path = out / "report.json"
    if not report_path.exists():
        row["flown"] = {"exit": proc.returncode, "error": proc.stderr.strip()[-300:]}
        print(f"  NOT flown {path.stem}: exit {proc.returncode}", file=sys.stderr)
        return
    report = json.loads(report_path.read_text())
    sep = report["separation"]
    row["flown"] = {
        "exit": proc.returncode,
        "outcome": report.get("outcome"),
        "min_centre_distance_m": sep.get("min_centre_distance_m"),
        "violations": len(sep.get("violations", [])),
        "contacts": sum(1 for v in report["vehicles"] if v.get("crashed")),
        "holds": sep.get("watch", {}).get("holds", 0),
        "wall_s": round(wall_s, 1),
    }
    f = row["flown"]
    print(f"  flew {path.stem}: exit {f['exit']}, min {f['min_centre_distance_m']} m, "
          f"{f['contacts']} contact(s), {f['holds']} hold(s), {f['wall_s']} s", file=sys.stderr,
          flush=True)  # fmt: skip


def flown_summary(rows: list[dict[str, Any]], separation_m: float = 1.0) -> dict[str, Any]:
    """Flown scenarios: how many, the least separation, violations and contacts."""
    flown = [r["flown"] for r in rows if "flown" in r and "outcome" in r["flown"]]
    seps = [f["min_centre_distance_m"] for f in flown if f["min_centre_distance_m"] is not None]
    return {
        "flown": len(flown),
        "not_flown": sum(1 for r in rows if "flown" in r and "outcome" not in r["flown"]),
        "successes": sum(1 for f in flown if f["outcome"] == "success"),
        "min_flown_separation_m": min(seps) if seps else None,
        "separation_violations": sum(1 for s in seps if s < separation_m - 0.05),
        "contacts": sum(f["contacts"] for f in flown),
        "watch_holds": sum(f["holds"] for f in flown),
    }


def summary_of(rows: list[dict[str, Any]], classes: list[str], fly: bool) -> dict[str, Any]:
    """Print the per-class table (and the flown line) of the rows; return the JSON summary."""
    head = ("class", "runs", "before", "after", "min sep m", "overhead med", "overhead max")
    print(" ".join(f"{h:>12}" for h in (*head, "time med s", "time max s")))
    summary: dict[str, Any] = {}
    for kind in classes:
        rs = [r for r in rows if r["class"] == kind]
        if not rs:
            continue
        s = {
            "runs": len(rs),
            "conflicts_before": sum(r["conflicts_before"] for r in rs),
            "conflicts_after": sum(r["conflicts_after"] for r in rs),
            "min_predicted_separation_m": min(r["predicted_min_separation_m"] for r in rs),
            "median_overhead": statistics.median(r["makespan_overhead"] for r in rs),
            "max_overhead": max(r["makespan_overhead"] for r in rs),
            "median_time_s": statistics.median(r["deconfliction_s"] for r in rs),
            "max_time_s": max(r["deconfliction_s"] for r in rs),
        }
        if fly:
            s["flown"] = flown_summary(rs)
        summary[kind] = s
        cells = (
            kind, s["runs"], s["conflicts_before"], s["conflicts_after"],
            f"{s['min_predicted_separation_m']:.2f}", f"{100 * s['median_overhead']:.1f} %",
            f"{100 * s['max_overhead']:.1f} %", f"{s['median_time_s']:.3f}",
            f"{s['max_time_s']:.3f}",
        )  # fmt: skip
        print(" ".join(f"{c:>12}" for c in cells))
    big = [r["deconfliction_s"] for r in rows if r["vehicles"] == 32]
    big_cpu = [
        r["deconfliction_cpu_s"] for r in rows if r["vehicles"] == 32 and "deconfliction_cpu_s" in r
    ]
    out = {
        "bench": "deconflict",
        "scenarios": len(rows),
        "conflicts_before": sum(r["conflicts_before"] for r in rows),
        "conflicts_after": sum(r["conflicts_after"] for r in rows),
        "min_predicted_separation_m": min(r["predicted_min_separation_m"] for r in rows),
        "median_makespan_overhead": statistics.median(r["makespan_overhead"] for r in rows),
        "max_deconfliction_s_32": max(big) if big else None,
        "median_deconfliction_s_32": statistics.median(big) if big else None,
        "max_deconfliction_cpu_s_32": max(big_cpu) if big_cpu else None,
        "median_deconfliction_cpu_s_32": statistics.median(big_cpu) if big_cpu else None,
        "classes": summary,
    }
    if fly:
        out["flown"] = flown_summary(rows)
        f = out["flown"]
        print(f"flown: {f['flown']} scenarios ({f['successes']} success), least separation "
              f"{f['min_flown_separation_m']} m, {f['separation_violations']} violation(s), "
              f"{f['contacts']} contact(s), {f['watch_holds']} watch hold(s)")  # fmt: skip
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--seed-start", type=int, default=0, help="first seed (to run in chunks)")
    ap.add_argument("--sizes", default="4,8,16,32")
    ap.add_argument("--classes", default="rooms,doors,corridors,city")
    ap.add_argument(
        "--fly-max",
        type=int,
        default=0,
        help="also fly resolved scenarios of at most N vehicles (0: none)",
    )
    ap.add_argument("--fly-speed", type=float, default=10.0, help="simulator speed of the flights")
    ap.add_argument("--keep", type=Path, help="keep mission files and run folders in this folder")
    ap.add_argument("--rows", type=Path, help="append each scenario's row to this JSON-lines file")
    ap.add_argument(
        "--summarise",
        type=Path,
        nargs="+",
        help="only print the table and JSON line of rows saved by --rows (chunks merged)",
    )
    args = ap.parse_args()
    classes = args.classes.split(",")
    if args.summarise:
        saved = [json.loads(ln) for f in args.summarise for ln in f.read_text().splitlines() if ln]
        fly = any("flown" in r for r in saved)
        print(json.dumps(summary_of(saved, classes, fly)))
        return
    sizes = [int(s) for s in args.sizes.split(",")]
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        for kind in classes:
            for n in sizes:
                for seed in range(args.seed_start, args.seed_start + args.seeds):
                    r = run_one(kind, n, seed, folder)
                    if r is None:
                        continue
                    if n <= args.fly_max and r["conflicts_after"] == 0:
                        fly_one(r, folder, args.fly_speed)
                    rows.append(r)
                    if args.rows:
                        with args.rows.open("a") as f:
                            f.write(json.dumps(r) + "\n")
    print(json.dumps(summary_of(rows, classes, bool(args.fly_max))))


if __name__ == "__main__":
    main()
