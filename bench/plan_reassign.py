"""Benchmark of in-flight re-assignment on the hard map of issue 14.

The tall-building city (:func:`gcs.planning.citymap.generate_tall_city`, 100 agents and 100
goals) is planned once from the pads, as ``gcs fly`` does. Then every vehicle is put at a
point of its planned path (``--along``, a fraction of its voxel path: in the air, between
buildings) and the goals are assigned again from there, with exactly the call
:func:`gcs.core.reassign.replan` makes: ``plan_mission`` with ``starts_m``, ``agent_ids``,
``goal_ids``, the flight's world and ``allow_partial``, in the ground station's warm
process. Cases: the operator's re-plan (all 100 vehicles), and one vehicle lost (99 left for
100 goals). The core's deconfliction of the new paths (``deconflict_replan``) comes after
this call and is not timed here.

Prints one line per case (median of ``--repeats`` wall and CPU seconds, exact searches) and,
LAST, one JSON line. Run: ``.venv/bin/python bench/plan_reassign.py``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.plan import tall_mission  # noqa: E402
from gcs.core.reassign import full_matrix_for  # noqa: E402
from gcs.mission.spec import Mission, Vec3  # noqa: E402
from gcs.planning.citymap import generate_tall_city  # noqa: E402
from gcs.planning.plan import plan_mission  # noqa: E402
from gcs.planning.plan_types import PlanResult  # noqa: E402
from gcs.planning.world import VoxelWorld  # noqa: E402

TARGET_S = 1.0


def in_flight(world: VoxelWorld, plan: PlanResult, along: float) -> dict[str, Vec3]:
    """Each planned vehicle at the voxel ``along`` its path (0 = pad, 1 = goal)."""
    out: dict[str, Vec3] = {}
    for aid, p in plan.paths.items():
        vox = p.voxels[min(len(p.voxels) - 1, int(along * (len(p.voxels) - 1)))]
        out[aid] = world.voxel_center(vox)
    return out


def replan_once(
    mission: Mission, world: VoxelWorld, starts: dict[str, Vec3], goals: list[str]
) -> tuple[float, float, PlanResult]:
    """The planner call of gcs.core.reassign.replan; (wall s, CPU s, result)."""
    t0, c0 = time.perf_counter(), time.process_time()
    result = plan_mission(
        mission,
        full_matrix=full_matrix_for(len(starts), len(goals)),
        starts_m=starts,
        agent_ids=list(starts),
        goal_ids=goals,
        world=world,
        allow_partial=True,
    )
    return time.perf_counter() - t0, time.process_time() - c0, result


def bench(n: int, seed: int, along: float, repeats: int) -> dict[str, Any]:
    city = generate_tall_city(seed=seed, n_agents=n, n_goals=n)
    mission = tall_mission(city, ROOT / "bench" / "tall.toml")
    world = city.world
    first = plan_mission(mission, full_matrix=False, world=world)
    starts = in_flight(world, first, along)
    goals = [g.id for g in mission.goals]
    lost = dict(list(starts.items())[1:])
    out: dict[str, Any] = {"agents": n, "goals": n, "along": along}
    for case, s in (("operator_replan", starts), ("one_lost", lost)):
        walls, cpus, result = [], [], None
        for _ in range(repeats):
            wall, cpu, result = replan_once(mission, world, s, goals)
            walls.append(wall)
            cpus.append(cpu)
        assert result is not None
        out[case] = {
            "vehicles": len(s),
            "wall_s": statistics.median(walls),
            "cpu_s": statistics.median(cpus),
            "exact_pairs": int(result.cost_exact.sum()),
            "assigned": len(result.assignment.pairs),
            "all_assigned_exact": all(
                bool(result.cost_exact[i, j]) for i, j in result.assignment.pairs
            ),
            "timings_s": result.timings_s,
        }
    out["load_avg_1min"] = os.getloadavg()[0]
    out["met"] = all(out[c]["wall_s"] < TARGET_S for c in ("operator_replan", "one_lost"))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--agents", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--along", type=float, default=0.5, help="fraction of each path flown")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    out = bench(args.agents, args.seed, args.along, args.repeats)
    for case in ("operator_replan", "one_lost"):
        o = out[case]
        stages = " ".join(f"{k} {v:.2f}" for k, v in o["timings_s"].items())
        print(
            f"re-assign {o['vehicles']} vehicles in flight x {out['goals']} goals, tall city: "
            f"{o['wall_s']:.2f} s wall (target < {TARGET_S:.0f} s), {o['cpu_s']:.2f} s CPU, "
            f"{o['exact_pairs']} exact pairs; {stages}"
        )
    print(f"load average (1 min) at the end: {out['load_avg_1min']:.1f}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
